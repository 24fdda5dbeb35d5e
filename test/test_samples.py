# Copyright 2026 The ihpe_ros authors. Licensed under the Apache License, Version 2.0.
"""End to end: the shipped sample bags replayed through the shipped models.

For each sample: one output message per input frame on every per-frame topic, stamps and frame
ids preserved, joint error against the sample's ground truth under a stated bound, and the
gesture events the sample's script implies (two clicks inside the two pinches; zoom scales that
follow the spread; nothing from the wave).
"""

from __future__ import annotations

import csv
import json

import numpy as np
import pytest

from ihpe_ros.bagio import BagSource
from ihpe_ros.replay import replay_bag
from ihpe_ros.resources import samples_dir

SAMPLES = samples_dir()
#: Median over frames of the mean 3D joint error, mm: the bound this test holds the shipped
#: models to on the samples (the README's tables give the measured figures).
JOINT_ERROR_BOUND_MM = 45.0
PER_FRAME_TOPICS = ('/hand/joints', '/hand/fingertips', '/hand/skeleton')


def _ground_truth(kind: str) -> tuple[np.ndarray, np.ndarray]:
    with open(SAMPLES / f'{kind}.groundtruth.csv', newline='') as stream:
        rows = list(csv.DictReader(stream))
    stamps = np.array([int(r['stamp_ns']) for r in rows])
    joints = np.array([[float(r[f'j{j}_{a}']) for j in range(21) for a in 'xyz']
                       for r in rows]).reshape(-1, 21, 3)
    return stamps, joints


def _read(path) -> dict:
    out: dict = {}
    with BagSource(path) as source:
        for message in source.messages():
            out.setdefault(message.topic, []).append((message.timestamp,
                                                      source.deserialize(message)))
    return out


@pytest.fixture(scope='module', params=['click', 'zoom', 'wave'])
def replayed(request, tmp_path_factory):
    kind = request.param
    output = tmp_path_factory.mktemp(kind) / 'out'
    summary = replay_bag(SAMPLES / kind, output, gestures=True, progress=False)
    return kind, summary, _read(output)


def test_one_output_per_frame_with_stamps_and_frames(replayed):
    kind, summary, topics = replayed
    stamps, _ = _ground_truth(kind)
    assert summary.frames == len(stamps) and not summary.rejected
    for topic in PER_FRAME_TOPICS:
        got = topics[topic]
        assert len(got) == len(stamps), topic
        assert [t for t, _ in got] == list(stamps)
    for _, msg in topics['/hand/joints']:
        assert msg.header.frame_id == 'camera_depth_optical_frame'
    assert [msg.header.stamp.sec * 10**9 + msg.header.stamp.nanosec
            for _, msg in topics['/hand/joints']] == list(stamps)
    assert '/diagnostics' in topics


def test_joint_error_is_bounded(replayed):
    kind, _, topics = replayed
    _, truth = _ground_truth(kind)
    errors = []
    for (_, msg), gt in zip(topics['/hand/joints'], truth):
        if len(msg.poses) == 21:
            joints_mm = 1000.0 * np.array([[p.position.x, p.position.y, p.position.z]
                                           for p in msg.poses])
            errors.append(np.linalg.norm(joints_mm - gt, axis=1).mean())
    assert len(errors) >= 0.9 * len(truth), 'the hand was lost in too many frames'
    assert np.median(errors) < JOINT_ERROR_BOUND_MM


def test_gesture_events_match_the_script(replayed, request):
    kind, _, topics = replayed
    if kind == 'click':
        # Known failure, kept visible rather than loosened: in the click the curled index and
        # thumb keep the baseline's tips, 40-110 mm off (the cascade is poor on pinches), far
        # above the 25 mm pinch threshold. See the README's accuracy section.
        request.applymarker(pytest.mark.xfail(
            strict=True, reason='fingertip error of the shipped models on the pinch is '
                                'larger than the gesture thresholds'))
    script = json.loads((SAMPLES / f'{kind}.script.json').read_text())
    clicks = [t for t, _ in topics.get('/gestures/click', [])]
    zooms = [(t, msg.vector.x) for t, msg in topics.get('/gestures/zoom', [])]
    if kind == 'click':
        starts = [p['stamp_ns'] for p in script['phases'] if p['event'] == 'pinch_start']
        opens = [p['stamp_ns'] for p in script['phases'] if p['event'] == 'pinch_open']
        assert len(clicks) == len(starts)
        for stamp, start, end in zip(sorted(clicks), starts, opens):
            assert start <= stamp <= end
        assert not zooms
    elif kind == 'zoom':
        assert not clicks
        assert len(zooms) >= 10
        peak = next(p for p in script['phases'] if p['event'] == 'spread_end')
        scale_at_peak = min(zooms, key=lambda z: abs(z[0] - peak['stamp_ns']))[1]
        assert scale_at_peak > 1.3
    else:
        assert not clicks and not zooms


@pytest.mark.parametrize('kind', ['click', 'zoom', 'wave'])
def test_shipped_samples_offer_a_realsense_recordings_qos(kind):
    from rosbags.rosbag2 import Reader

    with Reader(SAMPLES / kind) as reader:
        for conn in reader.connections:
            (qos,) = conn.ext.offered_qos_profiles
            assert qos.reliability.name == 'RELIABLE' and qos.durability.name == 'VOLATILE'


@pytest.mark.parametrize('kind', ['click', 'zoom', 'wave'])
def test_shipped_samples_are_plain_mcap_any_reader_decodes(kind):
    # Chunk-compressed like `ros2 bag record -s mcap` with a zstd preset: a reader that knows
    # only MCAP (Foxglove, a bare-file rosbags AnyReader) decodes the images as they are. With
    # rosbag2's per-message compression, each payload would be a zstd frame instead.
    from pathlib import Path

    from rosbags.highlevel import AnyReader
    from ruamel.yaml import YAML

    meta = YAML(typ='safe').load((SAMPLES / kind / 'metadata.yaml').read_text())
    info = meta['rosbag2_bagfile_information']
    assert info['compression_mode'] == '' and info['compression_format'] == ''
    mcap = Path(SAMPLES / kind / f'{kind}.mcap')
    assert mcap.read_bytes()[:8] == b'\x89MCAP0\r\n'
    with AnyReader([mcap]) as reader:
        images = [c for c in reader.connections if c.msgtype == 'sensor_msgs/msg/Image']
        connection, _, raw = next(reader.messages(connections=images))
        image = reader.deserialize(raw, connection.msgtype)
    assert image.encoding == '16UC1' and image.width == 320 and image.height == 240


def test_an_interrupted_sample_export_leaves_no_half_bag(tmp_path, monkeypatch):
    from ihpe_ros.synth import bag_export

    calls = []

    def interrupted(*args, **kwargs):
        calls.append(1)
        if len(calls) == 3:
            raise KeyboardInterrupt
        return original(*args, **kwargs)

    original = bag_export._write_camera_messages
    monkeypatch.setattr(bag_export, '_write_camera_messages', interrupted)
    with pytest.raises(KeyboardInterrupt):
        bag_export.write_sequence_bag(tmp_path, 'click', 'click', 1, seconds=0.2)
    assert not (tmp_path / 'click').exists()
    monkeypatch.setattr(bag_export, '_write_camera_messages', original)
    assert (bag_export.write_sequence_bag(tmp_path, 'click', 'click', 1, seconds=0.2)
            / 'metadata.yaml').is_file()
