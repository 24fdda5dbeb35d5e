# Copyright 2026 The ihpe_ros authors. Licensed under the Apache License, Version 2.0.
"""Damaged input bags and interrupted replays: what is readable is processed, skips are reported,
and the output is always a valid, finalised rosbag2 (opened here with rosbags' own Reader)."""

from __future__ import annotations

import sqlite3
import sys
from pathlib import Path

import numpy as np
import pytest
from rosbags.rosbag2 import Reader, StoragePlugin, Writer
from rosbags.typesys import Stores, get_types_from_msg, get_typestore

sys.path.insert(0, str(Path(__file__).resolve().parent / 'fake_rclpy'))

from ihpe_test_doubles import BlobTracker, K, disk  # noqa: E402

import ihpe_ros.replay as replay_module  # noqa: E402
from ihpe_ros.errors import BagError  # noqa: E402
from ihpe_ros.replay import OUTPUT_TOPICS, replay_bag  # noqa: E402
from ihpe_ros.ros.image_codec import encode_depth  # noqa: E402
from ihpe_ros.ros.messages import RosbagsFactory  # noqa: E402
from ihpe_ros.synth.bag_export import DEPTH_TOPIC, INFO_TOPIC, write_sequence_bag  # noqa: E402

T0 = 1_700_000_000_000_000_000
PERIOD = 33_333_333


def _store():
    ts = get_typestore(Stores.ROS2_JAZZY)
    ts.register(get_types_from_msg('float64 a\nstring b\n', 'other_pkg/msg/Unknown'))
    return ts


def write_bag(path, n=8, storage='mcap', info=True, unknown=True, compress=False):
    ts = _store()
    f = RosbagsFactory(ts)
    plugin = StoragePlugin.MCAP if storage == 'mcap' else StoragePlugin.SQLITE3
    w = Writer(path, version=8, storage_plugin=plugin)
    if compress:
        from rosbags.rosbag2 import CompressionFormat, CompressionMode
        w.set_compression(CompressionMode.STORAGE if storage == 'mcap'
                          else CompressionMode.MESSAGE, CompressionFormat.ZSTD)
    with w:
        c_img = w.add_connection(DEPTH_TOPIC, 'sensor_msgs/msg/Image', typestore=ts)
        c_info = w.add_connection(INFO_TOPIC, 'sensor_msgs/msg/CameraInfo', typestore=ts)
        c_unk = w.add_connection('/other', 'other_pkg/msg/Unknown', typestore=ts)
        c_str = w.add_connection('/chatter', 'std_msgs/msg/String', typestore=ts)
        for k in range(n):
            t = T0 + k * PERIOD
            head = f.new('std_msgs/msg/Header', stamp=f.new(
                'builtin_interfaces/msg/Time', sec=t // 10**9, nanosec=t % 10**9), frame_id='cam')
            if info:
                w.write(c_info, t, ts.serialize_cdr(f.new(
                    'sensor_msgs/msg/CameraInfo', header=head, width=80, height=60, k=K.copy()),
                    'sensor_msgs/msg/CameraInfo'))
            fields = encode_depth(disk(450.0 + k), '16UC1')
            fields['data'] = f.uint8_array(fields['data'])
            w.write(c_img, t + 10, ts.serialize_cdr(
                f.new('sensor_msgs/msg/Image', header=head, **fields), 'sensor_msgs/msg/Image'))
            if unknown:
                w.write(c_unk, t, ts.serialize_cdr(ts.types['other_pkg/msg/Unknown'](
                    a=float(k), b='x' * k), 'other_pkg/msg/Unknown'))
                w.write(c_str, t, ts.serialize_cdr(f.new('std_msgs/msg/String', data='hi'),
                                                   'std_msgs/msg/String'))
    return path


def assert_valid_output(path, expect_frames=None):
    """The output opens with rosbags' Reader; its index matches its content; no temp left."""
    path = Path(path)
    assert (path / 'metadata.yaml').exists()
    assert not list(path.parent.glob(f'.{path.name}.partial*'))
    ts = get_typestore(Stores.ROS2_JAZZY)
    counts = {}
    with Reader(path) as reader:
        assert set(OUTPUT_TOPICS) <= set(reader.topics)
        for conn, _, raw in reader.messages():
            ts.deserialize_cdr(raw, conn.msgtype)
            counts[conn.topic] = counts.get(conn.topic, 0) + 1
        for conn in reader.connections:
            assert conn.msgcount == counts.get(conn.topic, 0)
    if expect_frames is not None:
        for topic in ('/hand/joints', '/hand/fingertips', '/hand/skeleton'):
            assert counts.get(topic, 0) == expect_frames
    assert counts.get('/diagnostics', 0) >= 1
    return counts


@pytest.mark.parametrize('storage', ['mcap', 'sqlite3'])
def test_unknown_types_on_other_topics_are_ignored(tmp_path, storage):
    bag = write_bag(tmp_path / 'in', storage=storage)
    summary = replay_bag(bag, tmp_path / 'out', tracker=BlobTracker(), progress=False,
                         storage=storage)
    assert (summary.frames, summary.processed, summary.hands) == (8, 8, 8)
    assert not summary.rejected
    assert_valid_output(tmp_path / 'out', 8)


def test_bag_without_camera_info(tmp_path):
    bag = write_bag(tmp_path / 'in', info=False)
    summary = replay_bag(bag, tmp_path / 'out', tracker=BlobTracker(), progress=False)
    assert summary.info_topic is None or summary.info_topic == INFO_TOPIC
    assert summary.frames == 8 and summary.processed == 0
    assert dict(summary.rejected) == {'no_camera_info': 8}
    assert 'no_camera_info: 8' in summary.text()
    counts = assert_valid_output(tmp_path / 'out', 0)
    assert counts['/diagnostics'] >= 1


@pytest.mark.parametrize('compress', [False, True])
@pytest.mark.parametrize('keep', [0.2, 0.45, 0.7, 0.95])
def test_truncated_mcap_at_many_points(tmp_path, keep, compress):
    bag = write_bag(tmp_path / 'in', n=12, compress=compress)
    mcap = next(bag.glob('*.mcap'))
    data = mcap.read_bytes()
    mcap.write_bytes(data[:int(len(data) * keep)])
    if compress and keep < 0.3:
        # The one compressed chunk is cut: nothing readable, a clean error naming the bag.
        with pytest.raises(BagError, match=str(bag)):
            replay_bag(bag, tmp_path / 'out', tracker=BlobTracker(), progress=False)
        assert not (tmp_path / 'out').exists()
        return
    summary = replay_bag(bag, tmp_path / 'out', tracker=BlobTracker(), progress=False)
    # Uncompressed, the messages before the cut are read (two per 1/12 of the file: frame and
    # CameraInfo); compressed, the chunk ends early in the file and every frame is read.
    assert summary.frames == 12 if compress else int(12 * keep) - 1 <= summary.frames <= 12
    assert summary.problems, 'a truncated bag must be reported'
    assert summary.frames == summary.processed + sum(summary.rejected.values())
    assert_valid_output(tmp_path / 'out', summary.processed)


def test_empty_and_garbage_mcap(tmp_path):
    for name, content in (('empty.mcap', b''), ('junk.mcap', b'not an mcap at all' * 10),
                          ('magic.mcap', b'\x89MCAP0\r\n')):
        path = tmp_path / name
        path.write_bytes(content)
        with pytest.raises(BagError, match=name):
            replay_bag(path, tmp_path / f'out_{name}', tracker=BlobTracker(), progress=False)
        assert not (tmp_path / f'out_{name}').exists()
        assert not list(tmp_path.glob('.out_*'))


@pytest.mark.parametrize('where', ['first', 'middle', 'info'])
def test_sqlite_bag_with_a_broken_row(tmp_path, where):
    bag = write_bag(tmp_path / 'in', n=6, storage='sqlite3')
    db = next(bag.glob('*.db3'))
    con = sqlite3.connect(db)
    topic = INFO_TOPIC if where == 'info' else DEPTH_TOPIC
    ids = [r[0] for r in con.execute(
        'SELECT m.id FROM messages m JOIN topics t ON m.topic_id = t.id WHERE t.name = ? '
        'ORDER BY m.timestamp', (topic,))]
    target = ids[0] if where in ('first', 'info') else ids[3]
    con.execute("UPDATE messages SET data = X'0001FFFF7F' WHERE id = ?", (target,))
    con.commit()
    con.close()
    summary = replay_bag(bag, tmp_path / 'out', tracker=BlobTracker(), progress=False)
    assert summary.frames == 6
    if where == 'info':
        # the first CameraInfo is broken: the next readable one primes the replay, so every
        # frame is processed, and the broken row is reported
        assert not summary.rejected
        assert any('CameraInfo' in p for p in summary.problems)
        assert_valid_output(tmp_path / 'out', 6)
    else:
        assert dict(summary.rejected) == {'deserialize': 1}
        assert_valid_output(tmp_path / 'out', 5)


def test_sqlite_bag_with_a_deleted_topic(tmp_path):
    # Messages whose topic row is gone (their connection unknown) are skipped; the frames are
    # all processed. (rosbag2's schema has data NOT NULL: a null row cannot occur.)
    bag = write_bag(tmp_path / 'in', n=5, storage='sqlite3')
    db = next(bag.glob('*.db3'))
    con = sqlite3.connect(db)
    con.execute("DELETE FROM topics WHERE name = '/other'")
    con.commit()
    con.close()
    summary = replay_bag(bag, tmp_path / 'out', tracker=BlobTracker(), progress=False)
    assert summary.frames == 5 and summary.processed == 5
    assert_valid_output(tmp_path / 'out', 5)


def test_image_rows_pointing_to_no_topic_are_reported_against_the_index(tmp_path):
    # The reader skips a row whose topic is unknown without an error; the summary compares the
    # frames read with the bag's index so that the loss is not silent.
    bag = write_bag(tmp_path / 'in', n=6, storage='sqlite3')
    db = next(bag.glob('*.db3'))
    con = sqlite3.connect(db)
    ids = [r[0] for r in con.execute(
        'SELECT m.id FROM messages m JOIN topics t ON m.topic_id = t.id WHERE t.name = ? '
        'ORDER BY m.timestamp', (DEPTH_TOPIC,))]
    con.execute('UPDATE messages SET topic_id = 999 WHERE id = ?', (ids[2],))
    con.commit()
    con.close()
    summary = replay_bag(bag, tmp_path / 'out', tracker=BlobTracker(), progress=False)
    assert (summary.frames, summary.processed, summary.frames_indexed) == (5, 5, 6)
    assert any('index lists 6 messages' in p and '5 of them' in p for p in summary.problems)
    assert_valid_output(tmp_path / 'out', 5)


class InterruptingBar:
    """A progress bar whose n-th update raises KeyboardInterrupt (Ctrl-C during replay)."""

    def __init__(self, at):
        self.at, self.n = at, 0

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        return None

    def update(self, n=1):
        self.n += n
        if self.n == self.at:
            raise KeyboardInterrupt


@pytest.mark.parametrize('storage', ['mcap', 'sqlite3'])
@pytest.mark.parametrize('at', [1, 4, 8])
def test_ctrl_c_from_the_progress_bar_leaves_a_finalised_bag(tmp_path, monkeypatch, storage, at):
    bag = write_bag(tmp_path / 'in', n=8)
    monkeypatch.setattr(replay_module, '_progress', lambda total, desc: InterruptingBar(at))
    summary = replay_bag(bag, tmp_path / 'out', tracker=BlobTracker(), storage=storage)
    assert summary.interrupted
    # The frame whose bar update was interrupted is done: the summary and the core agree.
    assert summary.processed == summary.frames == at
    assert_valid_output(tmp_path / 'out', at)


def test_ctrl_c_from_the_tracker_on_a_synthetic_sequence(tmp_path):
    bag = write_sequence_bag(tmp_path, 'wave', 'wave', seed=2, seconds=0.5)

    class Stop(BlobTracker):
        def track_mm(self, depth, intrinsics):
            if len(self.calls) == 5:
                raise KeyboardInterrupt
            return super().track_mm(depth, intrinsics)

    summary = replay_bag(bag, tmp_path / 'out', tracker=Stop(), progress=False)
    assert summary.interrupted and summary.processed == 5
    assert 'interrupted; output finalised' in summary.text()
    assert_valid_output(tmp_path / 'out', 5)


def test_cli_interrupted_exit_code(tmp_path, monkeypatch, capsys):
    import argparse

    import ihpe_ros.ros.node_core as node_core
    from ihpe_ros.commands import replay as command

    bag = write_bag(tmp_path / 'in', n=6)
    monkeypatch.setattr(node_core, 'default_tracker_factory', lambda config: BlobTracker())
    monkeypatch.setattr(replay_module, '_progress', lambda total, desc: InterruptingBar(3))
    parser = argparse.ArgumentParser()
    command.add_arguments(parser)
    args = parser.parse_args([str(bag), '--output', str(tmp_path / 'out')])
    assert command.run(args) == 130
    assert 'interrupted' in capsys.readouterr().err
    assert_valid_output(tmp_path / 'out', 3)     # the third frame was done when Ctrl-C came


def test_error_in_the_writer_leaves_no_half_written_output(tmp_path, monkeypatch):
    """A failure other than Ctrl-C (e.g. disk full) while writing: no target, no temp folder."""
    bag = write_bag(tmp_path / 'in', n=6)
    from ihpe_ros import bagio

    real_write = bagio.SafeWriter.write
    calls = []

    def failing(self, topic, t, msg):
        calls.append(topic)
        if len(calls) == 7:
            raise OSError(28, 'No space left on device')
        return real_write(self, topic, t, msg)

    monkeypatch.setattr(bagio.SafeWriter, 'write', failing)
    with pytest.raises(OSError, match='No space'):
        replay_bag(bag, tmp_path / 'out', tracker=BlobTracker(), progress=False)
    # No partial folder and no target: a bag that looks complete but is not would mislead.
    assert not list(tmp_path.glob('.out.partial*'))
    assert not (tmp_path / 'out').exists()


def _write_raw_bag(path, messages, compression_mode=None):
    """A bag of ``(topic, msgtype, log_time_ns, message or raw bytes)``; ``compression_mode``
    'message' compresses each message with zstd, as ``ros2 bag record --compression-mode
    message`` does."""
    ts = get_typestore(Stores.ROS2_JAZZY)
    w = Writer(path, version=8, storage_plugin=StoragePlugin.MCAP)
    if compression_mode == 'message':
        from rosbags.rosbag2 import CompressionFormat, CompressionMode
        w.set_compression(CompressionMode.MESSAGE, CompressionFormat.ZSTD)
    conns = {}
    with w:
        for topic, msgtype, t, msg in messages:
            if topic not in conns:
                conns[topic] = w.add_connection(topic, msgtype, typestore=ts)
            raw = msg if isinstance(msg, bytes) else ts.serialize_cdr(msg, msgtype)
            w.write(conns[topic], t, raw)
    return path


def _frames(n, t0=T0, info_k=None, corrupt=()):
    """CameraInfo + depth image pairs; ``info_k[i]`` replaces the i-th CameraInfo's K (and P is
    left zero); images with index in ``corrupt`` are replaced by bytes that are not CDR."""
    f = RosbagsFactory()
    out = []
    for k in range(n):
        t = t0 + k * PERIOD
        head = f.new('std_msgs/msg/Header', stamp=f.new(
            'builtin_interfaces/msg/Time', sec=(t // 10**9) % 2**31, nanosec=t % 10**9),
            frame_id='cam')
        kk = K.copy() if info_k is None or k not in info_k else info_k[k]
        out.append((INFO_TOPIC, 'sensor_msgs/msg/CameraInfo', t, f.new(
            'sensor_msgs/msg/CameraInfo', header=head, width=80, height=60, k=kk)))
        if k in corrupt:
            out.append((DEPTH_TOPIC, 'sensor_msgs/msg/Image', t + 10, b'\x00\x01\x00\x00junk'))
            continue
        fields = encode_depth(disk(450.0 + k), '16UC1')
        fields['data'] = f.uint8_array(fields['data'])
        out.append((DEPTH_TOPIC, 'sensor_msgs/msg/Image', t + 10,
                    f.new('sensor_msgs/msg/Image', header=head, **fields)))
    return out


def _final_diagnostics(path):
    ts = get_typestore(Stores.ROS2_JAZZY)
    with Reader(path) as reader:
        conns = [c for c in reader.connections if c.topic == '/diagnostics']
        last = None
        for conn, _, raw in reader.messages(connections=conns):
            last = ts.deserialize_cdr(raw, conn.msgtype)
    return last, {kv.key: kv.value for kv in last.status[0].values}


@pytest.mark.parametrize('cut', [None, 0.6, -1])
def test_messages_compressed_one_by_one_without_metadata(tmp_path, cut):
    """A bare .mcap of a bag recorded with per-message zstd compression (only metadata.yaml
    says so), whole or truncated: its messages are decompressed while reading."""
    bag = _write_raw_bag(tmp_path / 'in', _frames(8), compression_mode='message')
    full = replay_bag(bag, tmp_path / 'out_folder', tracker=BlobTracker(), progress=False)
    assert (full.processed, sum(full.rejected.values())) == (8, 0)
    assert not any('zstd' in p for p in full.problems)       # rosbags did it, as metadata says
    mcap = next(bag.glob('*.mcap'))
    if cut is not None:
        data = mcap.read_bytes()
        mcap = tmp_path / 'cut.mcap'
        mcap.write_bytes(data[:int(len(data) * cut)] if cut > 0 else data[:cut])
    summary = replay_bag(mcap, tmp_path / 'out', tracker=BlobTracker(), progress=False)
    assert summary.processed >= (8 if cut in (None, -1) else 1)
    assert summary.processed == summary.frames and not summary.rejected
    assert any('zstd-compressed one by one' in p for p in summary.problems)
    assert len(summary.problems) == len(set(summary.problems))    # each problem said once
    assert_valid_output(tmp_path / 'out', summary.processed)


@pytest.mark.parametrize('which', [0, 3, 7])
def test_one_corrupt_message_of_a_per_message_compressed_bag_is_one_rejected_frame(tmp_path,
                                                                                   which):
    """A bag recorded with per-message compression (metadata.yaml says so) with one image's
    compressed bytes damaged: that frame is rejected, every other one is processed."""
    bag = _write_raw_bag(tmp_path / 'in', _frames(8), compression_mode='message')
    mcap = next(bag.glob('*.mcap'))
    with Reader(mcap) as reader:   # the bare file: its (still compressed) bytes as stored
        conns = [c for c in reader.connections if c.topic == DEPTH_TOPIC]
        stored = [raw for _, _, raw in reader.messages(connections=conns)]
    data = bytearray(mcap.read_bytes())
    at = data.find(stored[which])
    assert at > 0 and data.find(stored[which], at + 1) < 0
    data[at + len(stored[which]) // 2] ^= 0x55
    mcap.write_bytes(bytes(data))
    summary = replay_bag(bag, tmp_path / 'out', tracker=BlobTracker(), progress=False)
    assert (summary.frames, summary.processed) == (8, 7)
    assert dict(summary.rejected) == {'deserialize': 1}
    assert any('does not decompress' in p for p in summary.problems)
    assert not any('read error' in p or 'without the metadata' in p for p in summary.problems)
    assert_valid_output(tmp_path / 'out', 7)


def test_a_camera_info_of_another_namespace_is_used_with_a_note(tmp_path):
    # Only the colour camera's CameraInfo in the bag: it is used (often the same camera), and the
    # summary says it is not the depth image's sibling.
    colour_info = '/camera/camera/color/camera_info'
    frames = [(colour_info if topic == INFO_TOPIC else topic, msgtype, t, msg)
              for topic, msgtype, t, msg in _frames(3)]
    bag = _write_raw_bag(tmp_path / 'in', frames)
    summary = replay_bag(bag, tmp_path / 'out', tracker=BlobTracker(), progress=False)
    assert summary.info_topic == colour_info and summary.processed == 3
    assert any('no CameraInfo topic in /camera/camera/depth/' in p and colour_info in p
               for p in summary.problems)
    beside = replay_bag(_write_raw_bag(tmp_path / 'in2', _frames(3)), tmp_path / 'out2',
                        tracker=BlobTracker(), progress=False)
    assert not any('CameraInfo topic' in p for p in beside.problems)


def test_camera_info_counted_once_and_the_first_usable_one_primes(tmp_path):
    # The first CameraInfo is unusable (K and P zero): the frame before the next one is still
    # tracked with the first usable CameraInfo, and each CameraInfo is counted once.
    bag = _write_raw_bag(tmp_path / 'in', _frames(6, info_k={0: np.zeros(9)}))
    summary = replay_bag(bag, tmp_path / 'out', tracker=BlobTracker(), progress=False)
    assert (summary.frames, summary.processed) == (6, 6)
    assert not summary.rejected
    assert '1 unusable or undecodable CameraInfo messages ignored' in summary.problems
    _, values = _final_diagnostics(tmp_path / 'out')
    assert values['camera_infos'] == '5' and values['rejected.camera_info'] == '1'
    assert values['frames_received'] == '6' and values['frames_rejected'] == '0'


def test_undecodable_images_reach_the_diagnostics(tmp_path):
    bag = _write_raw_bag(tmp_path / 'in', _frames(6, corrupt={1, 4}))
    summary = replay_bag(bag, tmp_path / 'out', tracker=BlobTracker(), progress=False)
    assert (summary.frames, summary.processed) == (6, 4)
    assert dict(summary.rejected) == {'deserialize': 2}
    diag, values = _final_diagnostics(tmp_path / 'out')
    assert values['frames_received'] == '6' and values['frames_processed'] == '4'
    assert values['frames_rejected'] == '2' and values['rejected.deserialize'] == '2'
    assert diag.status[0].level == 1                             # WARN (a byte: int here)


def test_undecodable_images_advance_the_progress_bar(tmp_path, monkeypatch):
    bag = _write_raw_bag(tmp_path / 'in', _frames(6, corrupt={1, 4}))
    bars = []
    monkeypatch.setattr(replay_module, '_progress',
                        lambda total, desc: bars.append(InterruptingBar(0)) or bars[-1])
    summary = replay_bag(bag, tmp_path / 'out', tracker=BlobTracker())
    assert bars[0].n == summary.frames == 6


def test_log_times_after_2038_are_clamped_in_the_diagnostics_stamps(tmp_path):
    t0 = 2**31 * 10**9                                            # 19 January 2038, 03:14:08
    bag = _write_raw_bag(tmp_path / 'in', _frames(4, t0=t0))
    summary = replay_bag(bag, tmp_path / 'out', tracker=BlobTracker(), progress=False)
    assert summary.processed == 4
    assert any('clamped' in p for p in summary.problems)
    diag, _ = _final_diagnostics(tmp_path / 'out')
    assert (diag.header.stamp.sec, diag.header.stamp.nanosec) == (2**31 - 1, 999_999_999)
    with Reader(tmp_path / 'out') as reader:
        times = [t for c, t, _ in reader.messages() if c.topic == '/hand/joints']
    assert times == [t0 + k * PERIOD + 10 for k in range(4)]      # the bag's own log times


def test_a_bag_without_a_depth_image_topic_says_so(tmp_path):
    f = RosbagsFactory()
    colour = []
    for k in range(3):
        head = f.new('std_msgs/msg/Header', stamp=f.new('builtin_interfaces/msg/Time', sec=1,
                                                        nanosec=k), frame_id='cam')
        colour.append(('/camera/color/image_raw', 'sensor_msgs/msg/Image', T0 + k * PERIOD,
                       f.new('sensor_msgs/msg/Image', header=head, height=2, width=2,
                             encoding='rgb8', is_bigendian=0, step=6,
                             data=f.uint8_array(bytes(12)))))
    bag = _write_raw_bag(tmp_path / 'in', _frames(1)[:1] + colour)
    summary = replay_bag(bag, tmp_path / 'out', tracker=BlobTracker(), progress=False)
    assert summary.depth_topic == '/camera/color/image_raw'
    assert dict(summary.rejected) == {'encoding': 3}
    assert any('--depth-topic' in p for p in summary.problems)


def test_diagnostics_once_per_second_of_bag_time_and_at_the_end(tmp_path):
    bag = _write_raw_bag(tmp_path / 'in', _frames(75))              # 2.5 s at 30 Hz
    replay_bag(bag, tmp_path / 'out', tracker=BlobTracker(), progress=False)
    ts = get_typestore(Stores.ROS2_JAZZY)
    with Reader(tmp_path / 'out') as reader:
        conns = [c for c in reader.connections if c.topic == '/diagnostics']
        diags = [(t, ts.deserialize_cdr(raw, c.msgtype))
                 for c, t, raw in reader.messages(connections=conns)]
    times = [t for t, _ in diags]
    assert len(diags) == 3                                         # after 1 s, 2 s, and the end
    assert times[0] - T0 >= 10**9 and times[1] - times[0] >= 10**9
    assert times[-1] == T0 + 74 * PERIOD + 10                      # the last frame's log time
    processed = [int({kv.key: kv.value for kv in d.status[0].values}['window_frames_processed'])
                 for _, d in diags]
    assert sum(processed) == 75 and all(p > 0 for p in processed)


def test_rate_in_the_diagnostics_after_2038_is_still_measured(tmp_path):
    bag = _write_raw_bag(tmp_path / 'in', _frames(45, t0=2**31 * 10**9))   # 1.5 s at 30 Hz
    replay_bag(bag, tmp_path / 'out', tracker=BlobTracker(), progress=False)
    _, values = _final_diagnostics(tmp_path / 'out')
    assert float(values['rate_hz']) > 0


def test_priming_stops_after_a_bounded_number_of_camera_infos(tmp_path, monkeypatch):
    # A bag without any usable CameraInfo is not read through twice before the replay starts.
    from ihpe_ros.ros.node_core import TrackerCore

    seen = []
    original = TrackerCore.prime_camera_info

    def counting(self, msg):
        seen.append(msg)
        return original(self, msg)

    monkeypatch.setattr(TrackerCore, 'prime_camera_info', counting)
    bag = _write_raw_bag(tmp_path / 'in', _frames(40, info_k={k: np.zeros(9) for k in range(40)}))
    summary = replay_bag(bag, tmp_path / 'out', tracker=BlobTracker(), progress=False)
    assert len(seen) == replay_module._PRIME_MAX_INFOS
    assert summary.processed == 0 and dict(summary.rejected) == {'no_camera_info': 40}
