# Copyright 2026 The ihpe_ros authors. Licensed under the Apache License, Version 2.0.
"""Offline replay of synthetic bags written with rosbags into tmp_path."""

from __future__ import annotations

import sqlite3
import sys
from pathlib import Path

import numpy as np
import pytest

sys.path.insert(0, str(Path(__file__).resolve().parent / 'fake_rclpy'))

from ihpe_test_doubles import BlobTracker, K, disk  # noqa: E402
from rosbags.rosbag2 import StoragePlugin, Writer  # noqa: E402
from rosbags.typesys import Stores, get_types_from_msg, get_typestore  # noqa: E402

from ihpe_ros.bagio import BagSource, SafeWriter, find_topic  # noqa: E402
from ihpe_ros.errors import BagError, IhpeError  # noqa: E402
from ihpe_ros.replay import replay_bag  # noqa: E402
from ihpe_ros.ros.image_codec import encode_depth  # noqa: E402
from ihpe_ros.ros.messages import RosbagsFactory  # noqa: E402

DEPTH = '/camera/camera/depth/image_rect_raw'
INFO = '/camera/camera/depth/camera_info'
FRAME = 'camera_depth_optical_frame'
T0 = 1_700_000_000_000_000_000
PERIOD = 33_333_333


def _store():
    ts = get_typestore(Stores.ROS2_JAZZY)
    ts.register(get_types_from_msg('int32 x\n', 'my_pkg/msg/Thing'))
    return ts


def write_bag(path, n=6, storage='mcap', bad=(), info_from=0, extra_topic=True):
    """A RealSense-like bag: depth + camera_info at 30 Hz, a colour topic, an unknown type."""
    ts = _store()
    f = RosbagsFactory(ts)
    plugin = StoragePlugin.MCAP if storage == 'mcap' else StoragePlugin.SQLITE3
    with Writer(path, version=8, storage_plugin=plugin) as w:
        c_img = w.add_connection(DEPTH, 'sensor_msgs/msg/Image', typestore=ts)
        c_info = w.add_connection(INFO, 'sensor_msgs/msg/CameraInfo', typestore=ts)
        c_color = w.add_connection('/camera/camera/color/image_raw', 'sensor_msgs/msg/Image',
                                   typestore=ts)
        c_thing = w.add_connection('/thing', 'my_pkg/msg/Thing', typestore=ts)
        for k in range(n):
            t = T0 + k * PERIOD
            head = f.new('std_msgs/msg/Header', stamp=f.new(
                'builtin_interfaces/msg/Time', sec=t // 10**9, nanosec=t % 10**9), frame_id=FRAME)
            if k >= info_from:
                info = f.new('sensor_msgs/msg/CameraInfo', header=head, width=80, height=60,
                             k=K.copy(), distortion_model='plumb_bob')
                w.write(c_info, t, ts.serialize_cdr(info, 'sensor_msgs/msg/CameraInfo'))
            depth = disk(450.0 + 5 * k, centre=(30, 30 + k))
            fields = encode_depth(depth, '32FC1' if k % 2 else '16UC1', bigendian=k == 3)
            kind = dict(bad).get(k)
            if kind == 'encoding':
                fields['encoding'] = 'rgb8'
            elif kind == 'truncated':
                fields['data'] = fields['data'][:100]
            fields['data'] = f.uint8_array(fields['data'])
            img = f.new('sensor_msgs/msg/Image', header=head, **fields)
            raw = ts.serialize_cdr(img, 'sensor_msgs/msg/Image')
            if kind == 'corrupt':
                raw = raw[:40]
            w.write(c_img, t + 1000, raw)
            if extra_topic:
                w.write(c_thing, t, ts.serialize_cdr(ts.types['my_pkg/msg/Thing'](x=k),
                                                     'my_pkg/msg/Thing'))
                color = f.new('sensor_msgs/msg/Image', header=head, height=1, width=1,
                              encoding='rgb8', step=3, data=np.zeros(3, np.uint8))
                w.write(c_color, t, ts.serialize_cdr(color, 'sensor_msgs/msg/Image'))
    return path


def read_out(path):
    out = {}
    with BagSource(path) as src:
        for m in src.messages():
            out.setdefault(m.topic, []).append((m.timestamp, src.deserialize(m)))
    return out


@pytest.mark.parametrize('storage', ['mcap', 'sqlite3'])
def test_replay_one_output_per_frame(tmp_path, storage):
    bag = write_bag(tmp_path / 'in', storage=storage)
    summary = replay_bag(bag, tmp_path / 'out', tracker=BlobTracker(), progress=False,
                         storage=storage, gestures=True)
    assert summary.depth_topic == DEPTH and summary.info_topic == INFO
    assert (summary.frames, summary.processed, summary.hands) == (6, 6, 6)
    out = read_out(tmp_path / 'out')
    assert {'/hand/joints', '/hand/fingertips', '/hand/skeleton', '/diagnostics'} <= set(out)
    for topic in ('/hand/joints', '/hand/fingertips', '/hand/skeleton'):
        assert len(out[topic]) == 6
        for k, (t, msg) in enumerate(out[topic]):
            assert t == T0 + k * PERIOD + 1000
            head = msg.header if hasattr(msg, 'header') else msg.markers[0].header
            assert head.frame_id == FRAME
            assert head.stamp.sec * 10**9 + head.stamp.nanosec == T0 + k * PERIOD
    joints = out['/hand/joints'][0][1]
    assert len(joints.poses) == 21 and joints.poses[0].position.z == pytest.approx(0.45, abs=2e-3)
    assert out['/diagnostics'][-1][1].status[0].values
    assert not list(tmp_path.glob('.out.partial*'))
    assert 'frames: 6' in summary.text()
    # The setup (opening the bag) is part of the call, and the rate after it is the higher one.
    assert 0 < summary.setup_s < summary.wall_s
    assert summary.throughput_hz > summary.rate_hz > 0


def test_replay_bad_frames_counted_and_continues(tmp_path):
    bag = write_bag(tmp_path / 'in', n=8, info_from=1,
                    bad=[(2, 'encoding'), (4, 'truncated'), (6, 'corrupt')])
    summary = replay_bag(bag, tmp_path / 'out', tracker=BlobTracker(), progress=False)
    assert summary.frames == 8
    # The frame before the first CameraInfo is tracked with it (the replay primes the
    # intrinsics); the three bad frames are counted by reason.
    assert dict(summary.rejected) == {'encoding': 1, 'size': 1, 'deserialize': 1}
    assert summary.processed == 5
    out = read_out(tmp_path / 'out')
    assert len(out['/hand/joints']) == 5
    values = {kv.key: kv.value for kv in out['/diagnostics'][-1][1].status[0].values}
    assert values['rejected.encoding'] == '1' and values['rejected.size'] == '1'


def test_replay_truncated_mcap(tmp_path):
    bag = write_bag(tmp_path / 'in', n=10, extra_topic=False)
    mcap = next(bag.glob('*.mcap'))
    data = mcap.read_bytes()
    mcap.write_bytes(data[:len(data) * 2 // 3])
    summary = replay_bag(bag, tmp_path / 'out', tracker=BlobTracker(), progress=False)
    assert 0 < summary.frames < 10
    assert any('truncated' in p for p in summary.problems)
    out = read_out(tmp_path / 'out')
    assert len(out['/hand/joints']) == summary.processed


def test_replay_sqlite_broken_row_and_single_file(tmp_path):
    bag = write_bag(tmp_path / 'in', n=5, storage='sqlite3', extra_topic=False)
    db = next(bag.glob('*.db3'))
    con = sqlite3.connect(db)
    con.execute("UPDATE messages SET data = X'00010203' WHERE id = (SELECT MAX(m.id) FROM "
                "messages m JOIN topics t ON m.topic_id = t.id WHERE t.name = ?)", (DEPTH,))
    con.commit()
    con.close()
    summary = replay_bag(db, tmp_path / 'out', tracker=BlobTracker(), progress=False)
    assert summary.frames == 5 and summary.rejected == {'deserialize': 1}


def test_output_must_not_exist_and_topics_by_type(tmp_path):
    bag = write_bag(tmp_path / 'in', n=2)
    (tmp_path / 'out').mkdir()
    with pytest.raises(BagError, match='exists already'):
        replay_bag(bag, tmp_path / 'out', tracker=BlobTracker(), progress=False)
    with pytest.raises(BagError, match='not in the bag'):
        replay_bag(bag, tmp_path / 'o2', tracker=BlobTracker(), depth_topic='/nope')
    topics = {'/a/color/image_raw': 'sensor_msgs/msg/Image', DEPTH: 'sensor_msgs/msg/Image'}
    assert find_topic(topics, 'sensor_msgs/msg/Image', prefer=('depth',)) == DEPTH
    from ihpe_ros.replay import _namespaces
    infos = {t: 'sensor_msgs/msg/CameraInfo' for t in (
        '/camera/camera/color/camera_info', '/camera/camera/aligned_depth_to_color/camera_info',
        INFO)}
    assert find_topic(infos, 'sensor_msgs/msg/CameraInfo', prefer=_namespaces(DEPTH)) == INFO
    with pytest.raises(BagError, match='does not exist'):
        replay_bag(tmp_path / 'missing', tmp_path / 'o3', tracker=BlobTracker())
    # A bad storage or a missing output folder is refused before any work: no overlay folder,
    # no model loading (the tracker factory would be called).
    for output, storage in ((tmp_path / 'o4', 'rosbag'), (tmp_path / 'no' / 'o5', 'mcap')):
        with pytest.raises(BagError, match='storage must be|does not exist'):
            replay_bag(bag, output, tracker=BlobTracker(), storage=storage,
                       overlay_dir=tmp_path / 'ov')
        assert not (tmp_path / 'ov').exists()
    with pytest.raises(ValueError, match='diagnostics_period_s must be positive'):
        replay_bag(bag, tmp_path / 'o6', tracker=BlobTracker(), diagnostics_period_s=0)
    (tmp_path / 'a_file').write_text('x')
    with pytest.raises(IhpeError, match='exists and is not a folder'):
        replay_bag(bag, tmp_path / 'o7', tracker=BlobTracker(), overlay_dir=tmp_path / 'a_file')
    assert not (tmp_path / 'o7').exists()


def test_safe_writer_finalises_on_interrupt(tmp_path):
    f = RosbagsFactory()
    with pytest.raises(KeyboardInterrupt):
        with SafeWriter(tmp_path / 'out') as w:
            w.add_topic('/x', 'std_msgs/msg/String')
            w.write('/x', 5, f.new('std_msgs/msg/String', data='hi'))
            raise KeyboardInterrupt
    out = read_out(tmp_path / 'out')
    assert out['/x'][0][1].data == 'hi'
    assert (tmp_path / 'out' / 'out.mcap').exists()
    # Any other exception (a full disk): no bag that looks complete, no partial folder left.
    with pytest.raises(OSError, match='disk full'):
        with SafeWriter(tmp_path / 'out2') as w:
            w.add_topic('/x', 'std_msgs/msg/String')
            w.write('/x', 5, f.new('std_msgs/msg/String', data='hi'))
            raise OSError('disk full')
    assert not (tmp_path / 'out2').exists()
    assert not list(tmp_path.glob('.out2.partial-*'))


def test_safe_writer_discards_even_when_closing_fails_and_keeps_the_first_error(tmp_path):
    # The full disk that failed a write can fail the close too: the partial bag still goes and
    # the caller still sees the error that stopped the block.
    f = RosbagsFactory()
    with pytest.raises(OSError, match='disk full'):
        with SafeWriter(tmp_path / 'out') as w:
            w.add_topic('/x', 'std_msgs/msg/String')
            w.write('/x', 5, f.new('std_msgs/msg/String', data='hi'))
            real_close = w._writer.close

            def failing_close():
                real_close()
                raise RuntimeError('close failed too')

            w._writer.close = failing_close
            raise OSError('disk full')
    assert not (tmp_path / 'out').exists()
    assert not list(tmp_path.glob('.out.partial-*'))


def test_overlay_and_cli(tmp_path, monkeypatch, capsys):
    bag = write_bag(tmp_path / 'in', n=3)
    summary = replay_bag(bag, tmp_path / 'out', tracker=BlobTracker(), progress=False,
                         overlay_dir=tmp_path / 'ov')
    assert summary.overlay_files == 3 and len(list((tmp_path / 'ov').glob('*.png'))) == 3
    import argparse

    import ihpe_ros.ros.node_core as node_core
    from ihpe_ros.commands import replay as command

    monkeypatch.setattr(node_core, 'default_tracker_factory', lambda config: BlobTracker())
    parser = argparse.ArgumentParser()
    command.add_arguments(parser)
    args = parser.parse_args([str(bag), '--output', str(tmp_path / 'o2'), '--no-progress',
                              '--gestures'])
    assert command.run(args) == 0
    assert 'hands found: 3' in capsys.readouterr().out
    with pytest.raises(BagError, match='exists already'):
        command.run(args)


def test_realsense_recorded_bag_with_qos_metadata(tmp_path):
    """Topic names and offered_qos_profiles as ``ros2 bag record`` writes them from a RealSense."""
    from rosbags.interfaces import (
        Qos,
        QosDurability,
        QosHistory,
        QosLiveliness,
        QosReliability,
        QosTime,
    )

    inf = QosTime(9223372036, 854775807)
    sensor = Qos(QosHistory.UNKNOWN, 0, QosReliability.BEST_EFFORT, QosDurability.VOLATILE, inf,
                 inf, QosLiveliness.AUTOMATIC, inf, False)
    ts = _store()
    f = RosbagsFactory(ts)
    with Writer(tmp_path / 'rs', version=8, storage_plugin=StoragePlugin.MCAP) as w:
        c_img = w.add_connection(DEPTH, 'sensor_msgs/msg/Image', typestore=ts,
                                 offered_qos_profiles=[sensor])
        c_info = w.add_connection(INFO, 'sensor_msgs/msg/CameraInfo', typestore=ts,
                                  offered_qos_profiles=[sensor])
        for k in range(3):
            t = T0 + k * PERIOD
            head = f.new('std_msgs/msg/Header', stamp=f.new(
                'builtin_interfaces/msg/Time', sec=t // 10**9, nanosec=t % 10**9), frame_id=FRAME)
            w.write(c_info, t, ts.serialize_cdr(f.new(
                'sensor_msgs/msg/CameraInfo', header=head, width=80, height=60, k=K.copy()),
                'sensor_msgs/msg/CameraInfo'))
            fields = encode_depth(disk(), '16UC1', row_padding=32)
            fields['data'] = f.uint8_array(fields['data'])
            w.write(c_img, t, ts.serialize_cdr(f.new('sensor_msgs/msg/Image', header=head,
                                                     **fields), 'sensor_msgs/msg/Image'))
    meta = (tmp_path / 'rs' / 'metadata.yaml').read_text()
    assert 'offered_qos_profiles' in meta and 'reliability: 2' in meta  # best effort
    summary = replay_bag(tmp_path / 'rs', tmp_path / 'out', tracker=BlobTracker(),
                         progress=False, storage='sqlite3')
    assert (summary.frames, summary.hands) == (3, 3)
    assert len(read_out(tmp_path / 'out')['/hand/joints']) == 3


def test_replay_interrupted_keeps_a_valid_bag(tmp_path):
    class Interrupting(BlobTracker):
        def track_mm(self, depth, intrinsics):
            if len(self.calls) == 3:
                raise KeyboardInterrupt
            return super().track_mm(depth, intrinsics)

    bag = write_bag(tmp_path / 'in', n=8)
    summary = replay_bag(bag, tmp_path / 'out', tracker=Interrupting(), progress=False)
    assert summary.interrupted and summary.processed == 3
    out = read_out(tmp_path / 'out')
    assert len(out['/hand/joints']) == 3 and '/diagnostics' in out
    assert not list(tmp_path.glob('.out.partial*'))


def test_compressed_output(tmp_path):
    f = RosbagsFactory()
    for storage in ('mcap', 'sqlite3'):
        with SafeWriter(tmp_path / storage, storage=storage, compress=True) as w:
            w.add_topic('/x', 'std_msgs/msg/String')
            for k in range(50):
                w.write('/x', k, f.new('std_msgs/msg/String', data='hello ' * 100))
        assert [m.data for _, m in read_out(tmp_path / storage)['/x']] == ['hello ' * 100] * 50


def test_serialisers_are_generated_before_the_first_frame(tmp_path):
    """Writer topics and the depth type get their (de)serialisers at setup, nested types too."""
    from ihpe_ros.bagio import prepare_types

    store = get_typestore(Stores.ROS2_JAZZY)
    with SafeWriter(tmp_path / 'out', typestore=store) as writer:
        writer.add_topic('/hand/fingertips', 'visualization_msgs/msg/MarkerArray')
        for name in ('visualization_msgs/msg/MarkerArray', 'visualization_msgs/msg/Marker',
                     'std_msgs/msg/Header', 'builtin_interfaces/msg/Time',
                     'geometry_msgs/msg/Pose', 'std_msgs/msg/ColorRGBA'):
            assert name in store.cache, name
    prepare_types(store, 'no_such/msg/Type')       # unknown: left to the first use
    assert 'no_such/msg/Type' not in store.cache
    with BagSource(write_bag(tmp_path / 'in', n=2)) as source:
        source.prepare('sensor_msgs/msg/Image')
        assert 'sensor_msgs/msg/Image' in source._reader.typestore.cache


def test_bag_with_an_incomplete_message_definition_replays(tmp_path):
    """A bag whose stored Image definition lacks the nested Header's: its frames are counted as
    rejected (deserialize), the replay does not crash on preparing the type."""
    ts = _store()
    f = RosbagsFactory(ts)
    image_def = ('std_msgs/Header header\nuint32 height\nuint32 width\nstring encoding\n'
                 'uint8 is_bigendian\nuint32 step\nuint8[] data\n')
    bag = tmp_path / 'incomplete'
    with Writer(bag, version=8, storage_plugin=StoragePlugin.MCAP) as w:
        conn = w.add_connection(DEPTH, 'sensor_msgs/msg/Image', msgdef=image_def,
                                rihs01='RIHS01_' + '0' * 64)
        for k in range(3):
            head = f.new('std_msgs/msg/Header', stamp=f.new('builtin_interfaces/msg/Time',
                                                            sec=k, nanosec=0), frame_id=FRAME)
            fields = encode_depth(disk(450.0, centre=(30, 30)), '16UC1')
            fields['data'] = f.uint8_array(fields['data'])
            img = f.new('sensor_msgs/msg/Image', header=head, **fields)
            w.write(conn, T0 + k * PERIOD, ts.serialize_cdr(img, 'sensor_msgs/msg/Image'))
    # Without a type hash the reader takes the bag's own (incomplete) definition.
    from ruamel.yaml import YAML
    yaml = YAML(typ='safe')
    meta = yaml.load((bag / 'metadata.yaml').read_text())
    for topic in meta['rosbag2_bagfile_information']['topics_with_message_count']:
        topic['topic_metadata']['type_description_hash'] = ''
    with open(bag / 'metadata.yaml', 'w') as stream:
        yaml.dump(meta, stream)
    summary = replay_bag(bag, tmp_path / 'out', progress=False, tracker=BlobTracker())
    assert summary.frames == 3 and summary.hands == 0
    assert summary.rejected == {'deserialize': 3}, summary.rejected
    assert (tmp_path / 'out' / 'metadata.yaml').exists()


def test_summary_says_gestures_were_on_even_without_events(tmp_path):
    from ihpe_ros.replay import ReplaySummary

    quiet = ReplaySummary('in', 'out', '/depth', '/info', gestures=True)
    assert 'gestures: 0 clicks, 0 zoom messages' in quiet.text()
    bag = write_bag(tmp_path / 'in', n=3)
    on = replay_bag(bag, tmp_path / 'out', tracker=BlobTracker(), gestures=True,
                    progress=False)
    assert f'gestures: {on.clicks} clicks, {on.zooms} zoom messages' in on.text()
    off = replay_bag(bag, tmp_path / 'out2', tracker=BlobTracker(), progress=False)
    assert 'gestures:' not in off.text()


@pytest.mark.parametrize('depth, info, noted', [
    ('/image_depth', '/camera_info', False),                       # both at the root
    ('/cam/depth/image_rect_raw', '/cam/depth/camera_info', False),
    ('/cam/depth/image_rect_raw', '/cam/color/camera_info', True),
    ('/image_depth', '/cam/camera_info', False),                   # root: every topic is beside
])
def test_the_camera_info_note_compares_namespaces(depth, info, noted):
    from ihpe_ros.replay import _new_summary

    problems = _new_summary(Path('in'), Path('out'), depth, info, None, False).problems
    assert any('may belong to another camera' in p for p in problems) == noted
    named = _new_summary(Path('in'), Path('out'), depth, info, None, False, info_topic=info)
    assert not any('another camera' in p for p in named.problems)   # the user chose it



@pytest.mark.parametrize('storage', ['mcap', 'sqlite3'])
@pytest.mark.parametrize('name', ['out[1]', '*x', 'plain'])
def test_output_bag_names_are_final_inside_and_out(tmp_path, storage, name):
    # The name is no glob pattern nor YAML to fix up afterwards, and the metadata rosbags embeds
    # in the storage file (mcap metadata record, sqlite3 metadata table) names the final file,
    # not the temporary one (Jazzy's sqlite3 reader takes the table's).
    from rosbags.rosbag2 import Reader

    bag = write_bag(tmp_path / 'in', storage=storage)
    replay_bag(bag, tmp_path / name, tracker=BlobTracker(), progress=False, storage=storage)
    suffix = '.mcap' if storage == 'mcap' else '.db3'
    assert sorted(p.name for p in (tmp_path / name).iterdir()) == sorted(
        ['metadata.yaml', name + suffix])
    with Reader(tmp_path / name) as reader:
        assert reader.message_count > 0
    stored = (tmp_path / name / (name + suffix)).read_bytes()
    assert b'.partial-' not in stored
    if storage == 'sqlite3':
        with sqlite3.connect(tmp_path / name / (name + suffix)) as db:
            (text,), = db.execute('select metadata from metadata').fetchall()
        assert f'- {name}{suffix}' in text or f"- '{name}{suffix}'" in text
    assert not list(tmp_path.glob('.*partial*'))


def test_depth_outranks_rect_when_choosing_the_image_topic():
    image = 'sensor_msgs/msg/Image'
    assert find_topic({'/camera/color/image_rect_color': image,
                       '/camera/depth_registered/image_raw': image}, image,
                      prefer=('depth', 'rect')) == '/camera/depth_registered/image_raw'
    assert find_topic({'/camera/camera/color/image_rect_raw': image,
                       '/camera/camera/depth/image_raw': image,
                       '/camera/camera/depth/image_rect_raw': image}, image,
                      prefer=('depth', 'rect')) == '/camera/camera/depth/image_rect_raw'
    assert find_topic({'/cam/Depth/raw': image, '/cam/color/raw': image}, image,
                      prefer=('depth',)) == '/cam/Depth/raw'


@pytest.mark.parametrize('n', [31, 32, 33])
def test_no_diagnostics_about_an_empty_last_period(tmp_path, n):
    # The periodic /diagnostics of the last frame used to be followed by the final one at the
    # same log time, reporting an empty period as a warning.
    bag = write_bag(tmp_path / 'in', n=n, extra_topic=False)
    replay_bag(bag, tmp_path / 'out', tracker=BlobTracker(), progress=False)
    diagnostics = read_out(tmp_path / 'out')['/diagnostics']
    times = [t for t, _ in diagnostics]
    assert len(times) == len(set(times))
    assert all(msg.status[0].level == 0 for _, msg in diagnostics), [
        msg.status[0].message for _, msg in diagnostics]


def test_a_camera_info_logged_after_the_last_image_adds_no_empty_diagnostics(tmp_path):
    # Drivers often log the CameraInfo just after its image; the final /diagnostics then came
    # 1 us after the periodic one and reported an empty period as a warning.
    ts = _store()
    f = RosbagsFactory(ts)
    with Writer(tmp_path / 'in', version=8, storage_plugin=StoragePlugin.MCAP) as w:
        c_img = w.add_connection(DEPTH, 'sensor_msgs/msg/Image', typestore=ts)
        c_info = w.add_connection(INFO, 'sensor_msgs/msg/CameraInfo', typestore=ts)
        for k in range(32):
            t = T0 + k * PERIOD
            head = f.new('std_msgs/msg/Header', stamp=f.new(
                'builtin_interfaces/msg/Time', sec=t // 10**9, nanosec=t % 10**9), frame_id=FRAME)
            fields = encode_depth(disk(450.0), '16UC1')
            fields['data'] = f.uint8_array(fields['data'])
            w.write(c_img, t, ts.serialize_cdr(f.new('sensor_msgs/msg/Image', header=head,
                                                     **fields), 'sensor_msgs/msg/Image'))
            cam = f.new('sensor_msgs/msg/CameraInfo', header=head, width=80, height=60,
                        k=K.copy(), distortion_model='plumb_bob')
            w.write(c_info, t + 1000, ts.serialize_cdr(cam, 'sensor_msgs/msg/CameraInfo'))
    replay_bag(tmp_path / 'in', tmp_path / 'out', tracker=BlobTracker(), progress=False)
    diagnostics = read_out(tmp_path / 'out')['/diagnostics']
    assert all(msg.status[0].level == 0 for _, msg in diagnostics), [
        msg.status[0].message for _, msg in diagnostics]
    # The live node's status name, which diagnostic aggregators are set up for.
    assert {msg.status[0].name for _, msg in diagnostics} == {'/hand_tracker: hand tracker'}
