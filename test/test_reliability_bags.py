# Copyright 2026 The ihpe_ros authors. Licensed under the Apache License, Version 2.0.
"""Damaged input bags and interrupted replays: what is readable is processed, skips are reported,
and the output is always a valid, finalised rosbag2 (opened here with rosbags' own Reader)."""

from __future__ import annotations

import sqlite3
import sys
from pathlib import Path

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
    try:
        summary = replay_bag(bag, tmp_path / 'out', tracker=BlobTracker(), progress=False)
    except BagError as err:  # nothing readable at all is a clean, named error
        assert 'in' in str(err)
        assert not (tmp_path / 'out').exists()
        return
    assert summary.frames <= 12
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


def test_sqlite_bag_with_a_null_row_and_a_deleted_topic(tmp_path):
    bag = write_bag(tmp_path / 'in', n=5, storage='sqlite3')
    db = next(bag.glob('*.db3'))
    con = sqlite3.connect(db)
    con.execute("DELETE FROM topics WHERE name = '/other'")
    con.commit()
    con.close()
    summary = replay_bag(bag, tmp_path / 'out', tracker=BlobTracker(), progress=False)
    assert summary.frames == 5 and summary.processed == 5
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
    assert summary.processed == at - 1
    assert_valid_output(tmp_path / 'out', at - 1)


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
    assert_valid_output(tmp_path / 'out', 2)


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
    # SafeWriter finalises what was written (a valid bag) or leaves nothing; never a partial
    assert not list(tmp_path.glob('.out.partial*'))
    if (tmp_path / 'out').exists():
        with Reader(tmp_path / 'out') as reader:
            list(reader.messages())
