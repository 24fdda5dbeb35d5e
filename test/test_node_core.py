# Copyright 2026 The ihpe_ros authors. Licensed under the Apache License, Version 2.0.
"""TrackerCore: newest frame wins, camera_info cache, rejections per reason, diagnostics."""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np
import pytest

sys.path.insert(0, str(Path(__file__).resolve().parent / 'fake_rclpy'))

from ihpe_test_doubles import BlobTracker, K, disk, image, info  # noqa: E402

from ihpe_ros.ros.gestures import decode_fingertips  # noqa: E402
from ihpe_ros.ros.messages import RosbagsFactory  # noqa: E402
from ihpe_ros.ros.node_core import NodeConfig, TrackerCore  # noqa: E402

F = RosbagsFactory()


def core(**config):
    return TrackerCore(F, tracker=BlobTracker(), config=NodeConfig(**config))


def test_no_camera_info_then_hand():
    c = core()
    assert c.process(image(disk())) is None
    assert c.stats.rejected['no_camera_info'] == 1
    c.on_camera_info(info())
    out = c.process(image(disk(), sec=3, nanosec=9))
    assert out.result.hand
    assert len(out.joints.poses) == 21
    assert (out.joints.header.stamp.sec, out.joints.header.stamp.nanosec) == (3, 9)
    assert out.joints.header.frame_id == 'cam_depth'
    for m in out.fingertips.markers + out.skeleton.markers:
        assert m.header.frame_id == 'cam_depth' and m.header.stamp.sec == 3
    z = out.joints.poses[0].position.z
    assert z == pytest.approx(0.5, abs=1e-3)  # metres
    assert [m.id for m in out.fingertips.markers] == [0, 1, 2, 3, 4]
    assert out.fingertips.markers[0].text == 'index:stretched'
    assert out.debug_image is None
    tips = decode_fingertips(out.fingertips)
    assert tips.stretched.all() and tips.tips_mm[0, 2] == pytest.approx(500, abs=1)


def test_no_hand_messages():
    c = core()
    c.on_camera_info(info())
    out = c.process(image(np.zeros((60, 80))))
    assert not out.result.hand
    assert out.joints.poses == []
    assert all(m.action == 2 and m.text.endswith(':none') for m in out.fingertips.markers)
    assert decode_fingertips(out.fingertips) is None
    assert all(m.action == 2 for m in out.skeleton.markers)


def test_folded_encoding_and_debug_image():
    c = TrackerCore(F, tracker=BlobTracker(stretched=(True, False, False, False, True)),
                    config=NodeConfig(publish_debug_image=True))
    c.on_camera_info(info())
    out = c.process(image(disk()))
    texts = [m.text for m in out.fingertips.markers]
    assert texts == ['index:stretched', 'middle:folded', 'ring:folded', 'little:folded',
                     'thumb:stretched']
    assert out.fingertips.markers[0].scale.x > out.fingertips.markers[1].scale.x
    assert out.debug_image.encoding == 'bgr8' and out.debug_image.height == 60
    assert out.debug_image.header.frame_id == 'cam_depth'
    F.typestore.serialize_cdr(out.debug_image, 'sensor_msgs/msg/Image')


@pytest.mark.parametrize('change, reason', [
    ({'encoding': 'rgb8'}, 'encoding'), ({'step': 3}, 'step'), ({'height': 0}, 'empty'),
    ({'data': np.zeros(5, np.uint8)}, 'size'),
])
def test_rejections_counted_by_reason(change, reason):
    logged = []
    c = TrackerCore(F, tracker=BlobTracker(), log=lambda r, t: logged.append(r))
    c.on_camera_info(info())
    assert c.process(image(disk(), **change)) is None
    assert c.stats.rejected == {reason: 1}
    assert logged == [reason]
    diag = c.diagnostics(2_000_000_000, 'cam')
    values = {kv.key: kv.value for kv in diag.status[0].values}
    assert values[f'rejected.{reason}'] == '1' and values['frames_rejected'] == '1'
    assert diag.status[0].level == 1


def test_bad_camera_info_ignored_and_mismatch():
    c = core()
    c.on_camera_info(info(k=np.zeros(9)))
    c.on_camera_info(object())
    assert c.stats.rejected['camera_info'] == 2 and c.camera_info is None
    c.on_camera_info(info(width=160, height=120, k=K * [2, 1, 2, 1, 2, 2, 1, 1, 1]))
    out = c.process(image(disk()))  # binned stream: intrinsics scaled by 0.5
    assert out is not None and out.intrinsics.width == 80
    c.on_camera_info(info(width=100, height=60))
    assert c.process(image(disk())) is None
    assert c.stats.rejected['camera_info_mismatch'] == 1


def test_tracker_errors_and_bad_output_are_contained():
    class Broken:
        def track_mm(self, depth, intrinsics):
            raise RuntimeError('boom')

    class NaNs(BlobTracker):
        def track_mm(self, depth, intrinsics):
            result = super().track_mm(depth, intrinsics)
            result.joints_mm[3] = np.nan
            return result

    c = TrackerCore(F, tracker=Broken())
    c.on_camera_info(info())
    assert c.process(image(disk())) is None
    assert c.stats.rejected['tracker_error'] == 1
    assert c.diagnostics(1).status[0].level == 2
    c = TrackerCore(F, tracker=NaNs())
    c.on_camera_info(info())
    out = c.process(image(disk()))
    assert not out.result.hand and out.joints.poses == []


def test_header_missing():
    c = core()
    c.on_camera_info(info())
    assert c.process(object()) is None
    assert c.stats.rejected['header'] == 1


def test_newest_frame_wins_under_a_fast_camera():
    """Frames offered at 90 Hz to a tracker that takes 3 frame times: only the newest is done."""
    c = core()
    c.on_camera_info(info())
    processed = []
    period_ns = 1_000_000_000 // 90
    for k in range(90):
        c.offer(image(disk(), sec=0, nanosec=k * period_ns), now_ns=k * period_ns)
        if k % 3 == 2:  # the worker becomes free every third frame
            out = c.process_pending(now_ns=k * period_ns)
            processed.append(out.stamp.nanosec // period_ns)
    assert processed == list(range(2, 90, 3))  # always the newest, never a stale frame
    assert c.stats.dropped == 60 and c.stats.processed == 30 and c.stats.received == 90
    assert c.process_pending() is None
    diag = c.diagnostics(1_000_000_000)
    values = {kv.key: kv.value for kv in diag.status[0].values}
    assert values['frames_dropped'] == '60'
    # Each processed frame is the newest, taken the moment it came (its stamp is now_ns): its
    # latency is its own processing time, never a wait behind stale frames. (Compared with the
    # processing time itself, not a wall-clock bound, which a loaded machine can exceed.)
    assert float(values['latency_ms_max']) <= float(values['processing_ms_max']) + 0.01


def test_diagnostics_rate_and_stamp():
    c = core()
    c.on_camera_info(info())
    c.start_window(0)
    for k in range(30):
        c.process(image(disk(), sec=0, nanosec=k * 33_000_000), now_ns=k * 33_000_000)
    diag = c.diagnostics(1_000_000_000, 'cam_depth')
    values = {kv.key: kv.value for kv in diag.status[0].values}
    assert float(values['rate_hz']) == pytest.approx(30.0)
    assert diag.header.stamp.sec == 1 and diag.status[0].hardware_id == 'cam_depth'
    assert diag.status[0].level == 0
    F.typestore.serialize_cdr(diag, 'diagnostic_msgs/msg/DiagnosticArray')


def test_smoothing_reduces_jitter():
    c = core(smoothing=True, smoothing_min_cutoff=0.5, smoothing_beta=0.0)
    c.on_camera_info(info())
    zs = []
    for k in range(40):
        out = c.process(image(disk(500.0 + (8 if k % 2 else -8)), sec=0,
                              nanosec=k * 33_000_000))
        zs.append(out.result.joints_mm[0, 2])
    assert np.ptp(zs[20:]) < 8.0


def test_smoothing_starts_afresh_for_another_cameras_frames():
    # A second camera remapped in within the filter's gap used to get the first one's joints
    # blended in (56 mm for a hand 100 mm away from the last).
    c = core(smoothing=True, smoothing_min_cutoff=0.5, smoothing_beta=0.0)
    c.on_camera_info(info())
    left = c.process(image(disk(500.0), sec=0, nanosec=0, frame='left_depth'))
    right = c.process(image(disk(560.0), sec=0, nanosec=33_000_000, frame='right_depth'))
    assert left.result.joints_mm[0, 2] == pytest.approx(500.0, abs=1.0)
    assert right.result.joints_mm[0, 2] == pytest.approx(560.0, abs=1.0)   # not blended
    again = c.process(image(disk(500.0), sec=0, nanosec=66_000_000, frame='right_depth'))
    assert 500.0 < again.result.joints_mm[0, 2] < 560.0      # same camera: smoothed


def test_other_parameter_changes_keep_the_smoothing_state():
    from dataclasses import replace

    c = core(smoothing=True)
    smoother = c._filter
    c.configure(replace(c.config, publish_debug_image=True))
    assert c._filter is smoother                      # the filter and its state are kept
    c.configure(replace(c.config, smoothing_beta=0.5))
    assert c._filter is not smoother and c._filter is not None
    c.configure(replace(c.config, smoothing=False))
    assert c._filter is None


def test_node_settings_reach_the_real_tracker():
    from ihpe_ros.ros.node_core import default_tracker_factory

    tracker = default_tracker_factory(NodeConfig(
        min_depth_m=0.2, max_depth_m=0.9, refine=False, verify_fingers=False,
        learned_naming=False, cascade_starts=5, vote_radius_mm=12.0, max_width=700,
        min_focal_px=50.0))
    settings = tracker.config
    assert settings.segmentation.min_depth_mm == pytest.approx(200.0)
    assert settings.segmentation.max_depth_mm == pytest.approx(900.0)
    assert not (settings.refine or settings.verify_fingers or settings.learned_naming)
    assert settings.cascade_starts == 5 and settings.voting.radius_mm == 12.0
    assert settings.max_width == 700 and settings.min_focal_px == 50.0
    # The defaults are the tracker's own.
    from ihpe_ros.tracker import TrackerConfig
    plain = default_tracker_factory(NodeConfig()).config
    assert (plain.max_width, plain.min_focal_px) == (TrackerConfig().max_width,
                                                     TrackerConfig().min_focal_px)


def test_camera_info_rejections_are_not_counted_as_frames():
    c = core()
    c.on_camera_info(info(k=np.zeros(9)))         # unusable: K and P zero
    c.on_camera_info(info())
    assert c.process(image(disk())).result.hand
    values = {kv.key: kv.value for kv in c.diagnostics(2_000_000_000).status[0].values}
    assert values['rejected.camera_info'] == '1'
    assert values['frames_rejected'] == '0' and values['window_frames_rejected'] == '0'
    assert values['window_camera_infos_rejected'] == '1'
    assert values['camera_infos'] == '1' and values['frames_processed'] == '1'


def test_prime_camera_info_counts_nothing():
    c = core()
    assert not c.prime_camera_info(info(k=np.zeros(9)))
    assert c.camera_info is None
    assert c.prime_camera_info(info())
    assert c.camera_info is not None
    assert c.stats.camera_infos == 0 and not c.stats.rejected


@pytest.mark.parametrize('width, height', [(4_294_967_295, 4_294_967_295), (2000, 1500),
                                           (8, 7), (160, 121)])
def test_camera_info_of_no_plausible_scale_is_a_mismatch(width, height):
    # 80x60 images: 160x120 (half) and 40x30 (twice) are scaled versions; these are not.
    c = core()
    c.on_camera_info(info(width=width, height=height))
    assert c.process(image(disk())) is None
    assert c.stats.rejected['camera_info_mismatch'] == 1


@pytest.mark.parametrize('width, height', [(160, 120), (40, 30)])
def test_camera_info_of_a_binned_stream_is_scaled(width, height):
    c = core()
    s = width / 80.0           # (pixel centres at integers: c' = (c + 0.5) s - 0.5)
    c.on_camera_info(info(k=[60 * s, 0, 40.5 * s - 0.5, 0, 60 * s, 30.5 * s - 0.5, 0, 0, 1],
                          width=width, height=height))
    out = c.process(image(disk()))
    assert out is not None and out.intrinsics.width == 80 and out.intrinsics.height == 60
    assert (out.intrinsics.fx, out.intrinsics.cx, out.intrinsics.cy) == pytest.approx(
        (60.0, 40.0, 30.0))


def test_camera_info_roi_and_binning_give_the_camera_of_the_image():
    # Calibrated at 320x240; the stream is the 160x120 window at (80, 60), binned 2x2: 80x60.
    c = core()
    roi = F.new('sensor_msgs/msg/RegionOfInterest', x_offset=80, y_offset=60, width=160,
                height=120, do_rectify=False)
    c.on_camera_info(info(k=[240.0, 0, 160, 0, 240, 120, 0, 0, 1], width=320, height=240,
                          binning_x=2, binning_y=2, roi=roi))
    out = c.process(image(disk()))
    assert out is not None and not c.stats.rejected
    assert (out.intrinsics.width, out.intrinsics.height) == (80, 60)
    # Binned pixel centres at 2 (u + 0.5) - 0.5 of the window's: c' = (c - offset + 0.5) / 2 - 0.5.
    assert (out.intrinsics.fx, out.intrinsics.fy, out.intrinsics.cx, out.intrinsics.cy) == (
        pytest.approx((120.0, 120.0, 39.75, 29.75)))


def test_a_loosely_filled_roi_still_gives_the_camera_meant():
    """Drivers that do not follow CameraInfo.msg to the letter: an roi that holds the crop the
    camera matrix already describes (offset + width past the message's width), an roi inside the
    image while the full image is published, an roi in binned pixels. Each frame gets the camera
    the old size matching gave it; an unusable roi is logged once, not counted."""
    logged = []
    c = TrackerCore(F, tracker=BlobTracker(), log=lambda reason, text: logged.append(reason))
    roi = F.new('sensor_msgs/msg/RegionOfInterest', x_offset=30, y_offset=0, width=80, height=60,
                do_rectify=True)
    for _ in range(3):
        c.on_camera_info(info(roi=roi))
    out = c.process(image(disk()))
    assert out is not None and (out.intrinsics.fx, out.intrinsics.cx) == (60.0, 40.0)
    assert logged == ['camera_info_roi'] and not c.stats.rejected
    inside = F.new('sensor_msgs/msg/RegionOfInterest', x_offset=20, y_offset=15, width=40,
                   height=30, do_rectify=False)
    c.on_camera_info(info(roi=inside))
    out = c.process(image(disk()))                  # the full 80x60 image
    assert (out.intrinsics.fx, out.intrinsics.cx, out.intrinsics.width) == (60.0, 40.0, 80)
    binned = F.new('sensor_msgs/msg/RegionOfInterest', x_offset=0, y_offset=0, width=80,
                   height=60, do_rectify=False)
    c.on_camera_info(info(k=[120.0, 0, 80.5, 0, 120, 60.5, 0, 0, 1], width=160, height=120,
                          binning_x=2, binning_y=2, roi=binned))
    out = c.process(image(disk()))                  # 80x60: the 160x120 camera binned
    assert (out.intrinsics.fx, out.intrinsics.cx, out.intrinsics.cy) == pytest.approx(
        (60.0, 40.0, 30.0))
    assert not c.stats.rejected


def test_a_mismatch_names_the_roi_window_the_camera_info_fits():
    # Calibrated 320x240, window 80x60 at (80, 60) binned 2x2: a 100x60 frame fits neither.
    logged = []
    c = TrackerCore(F, tracker=BlobTracker(),
                    log=lambda reason, text: logged.append((reason, text)))
    roi = F.new('sensor_msgs/msg/RegionOfInterest', x_offset=80, y_offset=60, width=160,
                height=120, do_rectify=False)
    c.on_camera_info(info(k=[240.0, 0, 160, 0, 240, 120, 0, 0, 1], width=320, height=240,
                          binning_x=2, binning_y=2, roi=roi))
    assert c.process(image(disk(shape=(60, 100)))) is None
    assert logged == [('camera_info_mismatch', 'CameraInfo is 320x240 (roi window 80x60) but '
                                               'the image is 100x60; skipping frame')]


def test_the_rectified_camera_matrix_p_is_used_over_k():
    c = core()
    p = np.array([66.0, 0, 41, 0, 0, 66.0, 31, 0, 0, 0, 1, 0])
    c.on_camera_info(info(p=p))                     # K: 60, 40, 30 (the raw image's)
    out = c.process(image(disk()))
    assert (out.intrinsics.fx, out.intrinsics.cx, out.intrinsics.cy) == (66.0, 41.0, 31.0)


def test_diagnostics_window_figures():
    """Each window figure from its own cause: drops, latency from the clock, hands, no frames."""
    c = core()
    c.on_camera_info(info())
    c.start_window(0)
    # Three frames offered, one processed: two dropped in this window.
    for k in range(3):
        c.offer(image(disk(), sec=0, nanosec=k), now_ns=k)
    c.process_pending(now_ns=40_000_000)           # 40 ms after the frame's stamp
    c.process(image(np.zeros((60, 80)), sec=0, nanosec=5), now_ns=5)   # no hand
    values = {kv.key: kv.value for kv in c.diagnostics(1_000_000_000).status[0].values}
    assert values['window_frames_dropped'] == '2' and values['frames_dropped'] == '2'
    assert values['hands_found'] == '1' and values['frames_processed'] == '2'
    # The stamp's age plus the frame's own processing (not a wall-clock bound: see above).
    longest_processing = float(values['processing_ms_max'])
    assert 40.0 <= float(values['latency_ms_max']) <= 40.0 + longest_processing + 0.01
    # A window without any frame: a warning that no depth frames came.
    quiet = c.diagnostics(2_000_000_000).status[0]
    assert quiet.level == 1 and 'no depth frames' in quiet.message       # WARN
    values = {kv.key: kv.value for kv in quiet.values}
    assert values['window_frames_dropped'] == '0' and values['frames_dropped'] == '2'
    # A window with only an unusable CameraInfo: still no depth frames, and the CameraInfo is
    # not counted among the rejected frames.
    c.on_camera_info(info(k=np.zeros(9)))
    only_info = c.diagnostics(3_000_000_000).status[0]
    assert only_info.level == 1 and 'no depth frames' in only_info.message
    assert '0 rejected' in only_info.message and '1 unusable camera_info' in only_info.message


def test_markers_expire_so_a_stalled_tracker_leaves_no_stale_hand():
    from ihpe_ros.ros.messages import MARKER_LIFETIME_S

    c = core()
    c.on_camera_info(info())
    out = c.process(image(disk()))
    for m in out.fingertips.markers + out.skeleton.markers:
        assert m.lifetime.sec + m.lifetime.nanosec * 1e-9 == pytest.approx(MARKER_LIFETIME_S)
    assert 0 < MARKER_LIFETIME_S <= 1.0
