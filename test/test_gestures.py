# Copyright 2026 The ihpe_ros authors. Licensed under the Apache License, Version 2.0.
"""Click (pinch with hysteresis and minimum hold) and zoom logic, and the gestures node wiring."""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np
import pytest

sys.path.insert(0, str(Path(__file__).resolve().parent / 'fake_rclpy'))

from ihpe_ros.result import TrackResult  # noqa: E402
from ihpe_ros.ros import gestures_node  # noqa: E402
from ihpe_ros.ros.gestures import (  # noqa: E402
    ClickEvent,
    Fingertips,
    GestureConfig,
    GestureDetector,
    ZoomEvent,
    decode_fingertips,
)
from ihpe_ros.ros.messages import RosbagsFactory, Stamp, fingertip_markers  # noqa: E402

F = RosbagsFactory()
MS = 1_000_000
ALL = np.ones(5, bool)


def tips(t_ms, pinch_mm=80.0, stretched=ALL, spread_mm=None, pair=(4, 0)):
    p = np.tile([0.0, 0.0, 500.0], (5, 1)) + np.arange(5)[:, None] * [30.0, 0, 0]
    p[4] = p[0] + [0.0, pinch_mm, 0.0]
    if spread_mm is not None:
        p[pair[0]] = p[pair[1]] + [spread_mm, 0.0, 0.0]
    return Fingertips(int(t_ms * MS), 'cam', p, np.asarray(stretched, bool))


def run(frames, **config):
    """Events of ``frames``; without ``config``, the unfiltered rules (median of 1 frame, no
    start slop)."""
    det = GestureDetector(GestureConfig(**{'zoom_median_frames': 1, 'zoom_start_mm': 0.0,
                                           **config}))
    return [(f.stamp_ns // MS if f else None, e) for f in frames for e in det.update(f)]


def test_click_needs_hold_and_hysteresis():
    dists = [80, 20, 20, 20, 20, 35, 20, 20, 20, 20, 50, 20, 20, 20, 20]
    events = run([tips(33 * k, d) for k, d in enumerate(dists)])
    clicks = [t for t, e in events if isinstance(e, ClickEvent)]
    # pinch starts at 33 ms; 2 frames and >= 60 ms -> confirmed at 99 ms; 35 mm (between
    # press_mm 25 and release_mm 45) does not release, so the four 20 mm frames after it give
    # no second click; 50 mm releases; the next pinch starts at 363 ms, confirmed at 429 ms.
    assert clicks == [99, 429]


def test_no_click_on_a_short_pinch_or_when_hand_lost():
    assert run([tips(0, 80), tips(33, 10), tips(66, 80)]) == []
    assert run([tips(0, 10), tips(33, 10), None, tips(99, 10)]) == []


def test_click_position_is_midpoint():
    det = GestureDetector(GestureConfig(min_hold_frames=1, min_hold_ms=0))
    (event,) = det.update(tips(0, 10))
    np.testing.assert_allclose(event.position_mm, [0, 5, 500])


def test_zoom_scale_relative_to_start():
    two = np.array([True, False, False, False, True])
    frames = [tips(33 * k, stretched=two, spread_mm=s) for k, s in
              enumerate([60, 60, 60, 90, 120])]
    zooms = [e for _, e in run(frames)]
    assert all(isinstance(e, ZoomEvent) for e in zooms)
    assert [round(e.scale, 3) for e in zooms] == [1.0, 1.5, 2.0]
    assert zooms[0].fingers == (4, 0)


def test_zoom_index_middle_and_not_for_open_hand():
    pair = np.array([True, True, False, False, False])
    frames = [tips(33 * k, stretched=pair, spread_mm=s, pair=(1, 0)) for k, s in
              enumerate([80, 80, 40])]
    assert [round(e.scale, 2) for _, e in run(frames)] == [0.5]
    assert run([tips(33 * k, spread_mm=40 + k) for k in range(6)]) == []


def test_a_tip_that_is_not_finite_ends_the_zoom_and_gives_no_event():
    two = np.array([True, False, False, False, True])
    frames = [tips(33 * k, stretched=two, spread_mm=60 + 10 * k) for k in range(8)]
    for f in frames[4:]:
        f.tips_mm[4, 0] = np.nan
    events = run(frames)
    assert events and all(t < 33 * 4 for t, _ in events)
    assert all(np.isfinite(e.scale) for _, e in events)


def test_decode_fingertips_refuses_positions_that_are_not_finite():
    joints = np.tile(np.float32([10, 20, 400]), (21, 1))
    msg = fingertip_markers(F, Stamp(4, 5, 'cam'), TrackResult(hand=True, joints_mm=joints,
                                                                stretched=np.ones(5, bool)))
    assert decode_fingertips(msg) is not None
    msg.markers[2].pose.position.y = float('inf')
    assert decode_fingertips(msg) is None


def test_config_validation():
    with pytest.raises(ValueError, match='press_mm < release_mm'):
        GestureConfig(press_mm=50, release_mm=40)


def test_decode_fingertips_roundtrip():
    joints = np.zeros((21, 3), np.float32)
    joints[[4, 8, 12, 16, 20]] = [[1, 2, 300], [4, 5, 600], [7, 8, 900], [1, 1, 100],
                                  [2, 2, 200]]
    stretched = np.array([1, 0, 1, 0, 1], bool)
    msg = fingertip_markers(F, Stamp(4, 5, 'cam'),
                            TrackResult(hand=True, joints_mm=joints, stretched=stretched))
    decoded = decode_fingertips(msg)
    np.testing.assert_allclose(decoded.tips_mm, joints[[4, 8, 12, 16, 20]], atol=1e-3)
    np.testing.assert_array_equal(decoded.stretched, stretched)
    assert decoded.stamp_ns == 4_000_000_005 and decoded.frame_id == 'cam'
    assert decode_fingertips(fingertip_markers(F, Stamp(4, 5, 'cam'),
                                               TrackResult.no_hand('x'))) is None


def test_node_parameters_config_file_and_detector_defaults_agree():
    from dataclasses import asdict

    from ruamel.yaml import YAML

    yaml_params = YAML(typ='safe').load(
        (Path(__file__).resolve().parents[1] / 'config' / 'tracker.yaml').read_text())
    node_defaults = {k: v[0] for k, v in gestures_node.GESTURE_PARAMETERS.items()}
    from_file = yaml_params['/**/hand_gestures']['ros__parameters']
    assert from_file == node_defaults
    assert {k: type(v) for k, v in from_file.items()} == {
        k: type(v) for k, v in node_defaults.items()}
    assert asdict(GestureConfig()) == node_defaults


def test_parameter_ranges_have_the_types_of_their_parameters(monkeypatch):
    # rcl_interfaces' range fields take only a float (FloatingPointRange) or an int
    # (IntegerRange): an int bound of a float parameter would stop the node under rclpy.
    monkeypatch.setitem(gestures_node.GESTURE_PARAMETERS, 'press_mm',
                        (25.0, 'press distance', (5, 200)))
    for name, (default, _, _) in gestures_node.GESTURE_PARAMETERS.items():
        d = gestures_node._descriptor(name)
        ranges = d.floating_point_range if isinstance(default, float) else d.integer_range
        assert len(ranges) == 1, name
        kind = float if isinstance(default, float) else int
        assert type(ranges[0].from_value) is kind and type(ranges[0].to_value) is kind, name


def test_gestures_node_wiring():
    node = gestures_node.GesturesNode(factory=F)
    assert node.fingertips_sub.topic == 'hand/fingertips'
    assert set(node.pubs) == {'gestures/click', 'gestures/zoom'}
    assert all(d.description for d in node.descriptors.values())
    joints = np.zeros((21, 3), np.float32)
    joints[:, 2] = 500
    joints[20, 1] = 10  # thumb tip 10 mm from the index tip
    result = TrackResult(hand=True, joints_mm=joints, stretched=np.ones(5, bool))
    for k in range(4):
        node.fingertips_callback(fingertip_markers(F, Stamp(0, k * 40 * MS, 'cam'), result))
    clicks = node.pubs['gestures/click'].published
    assert len(clicks) == 1 and clicks[0].header.stamp.nanosec == 80 * MS
    assert clicks[0].point.z == pytest.approx(0.5)
    node.fingertips_callback(object())  # garbage is contained
    assert node.set_parameters([type(node.get_parameter('press_mm'))('press_mm', value=60.0)]
                               )[0].successful is False


def test_zoom_survives_a_few_frames_without_the_pair_and_no_more():
    two = np.array([True, False, False, False, True])
    thumb_only = np.array([False, False, False, False, True])
    spreads = [60, 60, 90, None, None, 120, 120]
    frames = [tips(33 * k, stretched=two if s else thumb_only, spread_mm=s or 50)
              for k, s in enumerate(spreads)]
    events = run(frames, zoom_grace_frames=3)
    # No event while the index is missed; afterwards the zoom goes on from the same start.
    assert [(t, round(e.scale, 2)) for t, e in events] == [(66, 1.5), (165, 2.0), (198, 2.0)]
    # Four missed frames (one more than a grace of 3) end it: it starts again.
    spreads = [60, 60, 90, None, None, None, None, 120, 120, 120]
    frames = [tips(33 * k, stretched=two if s else thumb_only, spread_mm=s or 50)
              for k, s in enumerate(spreads)]
    assert [round(e.scale, 2) for _, e in run(frames, zoom_grace_frames=3)] == [1.5, 1.0]
    # The default grace (5) keeps it over those four.
    assert [round(e.scale, 2) for _, e in run(frames)] == [1.5, 2.0, 2.0, 2.0]
    # With no grace, one missed frame ends it.
    det = GestureDetector(GestureConfig(zoom_grace_frames=0, zoom_median_frames=1))
    events = [e for f in [tips(33 * k, stretched=two if s else thumb_only, spread_mm=s or 50)
                          for k, s in enumerate([60, 60, 90, None, 120, 120])]
              for e in det.update(f)]
    assert [round(e.scale, 2) for e in events] == [1.5]
    with pytest.raises(ValueError, match='zoom_grace_frames'):
        GestureConfig(zoom_grace_frames=-1)


def test_zoom_other_pair_for_a_frame_is_a_miss_once_the_zoom_runs():
    thumb_index = np.array([True, False, False, False, True])
    index_middle = np.array([True, True, False, False, False])
    spreads = [60, 60, 90, 'other', 120]
    frames = [tips(33 * k, stretched=index_middle if s == 'other' else thumb_index,
                   spread_mm=30 if s == 'other' else s, pair=(1, 0) if s == 'other' else (4, 0))
              for k, s in enumerate(spreads)]
    # The index named the middle for one frame: no event then, and the zoom goes on.
    assert [(t, round(e.scale, 2)) for t, e in run(frames)] == [(66, 1.5), (132, 2.0)]
    # Held longer than the grace, the other pair starts a zoom of its own.
    frames = frames[:3] + [tips(33 * (3 + k), stretched=index_middle, spread_mm=70, pair=(1, 0))
                           for k in range(8)]
    events = [e for _, e in run(frames, zoom_grace_frames=2)]
    assert events[0].fingers == (4, 0) and events[-1].fingers == (0, 1)
    # Before the zoom runs (d0 just taken, no event yet), the other pair restarts at once.
    frames = [tips(0, stretched=thumb_index, spread_mm=80),
              tips(33, stretched=thumb_index, spread_mm=80),
              tips(66, stretched=index_middle, spread_mm=60, pair=(1, 0)),
              tips(99, stretched=index_middle, spread_mm=60, pair=(1, 0)),
              tips(132, stretched=index_middle, spread_mm=90, pair=(1, 0))]
    assert [(round(e.scale, 2), e.fingers) for _, e in run(frames)] == [(1.5, (0, 1))]
    # A pair whose start spread is too small to zoom does not hold the other pair back.
    frames = ([tips(33 * k, stretched=index_middle, spread_mm=12, pair=(1, 0)) for k in range(5)]
              + [tips(33 * (5 + k), stretched=thumb_index, spread_mm=s)
                 for k, s in enumerate([60, 60, 90])])
    assert [(round(e.scale, 2), e.fingers) for _, e in run(frames)] == [(1.5, (4, 0))]


def test_zoom_goes_on_over_a_thumb_index_distance_that_does_not_press():
    two = np.array([True, False, False, False, True])
    # The fourth frame's thumb tip lands 10 mm from the index tip: a pinch not yet pressed.
    spreads = [60, 60, 90, 10, 90, 120]
    frames = [tips(33 * k, stretched=two, spread_mm=s) for k, s in enumerate(spreads)]
    events = run(frames)
    assert all(isinstance(e, ZoomEvent) for _, e in events)
    assert [(t, round(e.scale, 2)) for t, e in events] == [(66, 1.5), (132, 1.5), (165, 2.0)]
    # Held long enough, the pinch presses: a click, and the zoom ends.
    spreads = [60, 60, 90, 10, 10, 10, 90, 90, 90]
    frames = [tips(33 * k, stretched=two, spread_mm=s) for k, s in enumerate(spreads)]
    kinds = [(t, type(e).__name__) for t, e in run(frames)]
    assert kinds[:2] == [(66, 'ZoomEvent'), (165, 'ClickEvent')]   # held 2 frames and 60 ms
    assert all(t >= 264 for t, kind in kinds[2:])      # a new zoom, once released


def test_zoom_spread_is_the_median_of_the_last_frames():
    two = np.array([True, False, False, False, True])
    spreads = [60, 60, 60, 300, 60, 90, 90, 90]          # one wild fingertip at the 4th frame
    frames = [tips(33 * k, stretched=two, spread_mm=s) for k, s in enumerate(spreads)]
    raw = [round(e.scale, 2) for _, e in run(frames)]
    assert raw == [1.0, 5.0, 1.0, 1.5, 1.5, 1.5]
    # The default median of 3: the 5.0 is gone.
    filtered = [round(e.scale, 2) for _, e in run(frames, zoom_median_frames=3)]
    assert filtered == [1.0, 1.0, 1.0, 1.5, 1.5, 1.5]
    assert [e.spread_mm for _, e in run(frames, zoom_median_frames=3)][-1] == pytest.approx(90)
    # Started after 3 frames, a wild first value does not make the start spread.
    frames = [tips(33 * k, stretched=two, spread_mm=s)
              for k, s in enumerate([200, 60, 60, 60, 60, 90, 90, 90])]
    zooms = [e for _, e in run(frames, zoom_median_frames=3, zoom_min_frames=3)]
    assert zooms[0].start_spread_mm == pytest.approx(60)
    assert [round(e.scale, 2) for e in zooms] == [1.0, 1.0, 1.0, 1.5, 1.5]
    # Frames without the pair age the median out: after a gap it follows the new spread.
    thumb_only = np.array([False, False, False, False, True])
    frames = [tips(33 * k, stretched=two if s else thumb_only, spread_mm=s or 50)
              for k, s in enumerate([60, 60, 60, 60, None, None, None, 150, 150])]
    assert [round(e.scale, 2) for _, e in run(frames, zoom_median_frames=3)] == [1.0, 1.0, 2.5,
                                                                                  2.5]
    with pytest.raises(ValueError, match='zoom_median_frames'):
        GestureConfig(zoom_median_frames=0)


def test_zoom_shows_only_once_the_spread_moved_beyond_the_start_slop():
    two = np.array([True, False, False, False, True])
    frames = [tips(33 * k, stretched=two, spread_mm=s) for k, s in
              enumerate([60, 60, 64, 56, 68, 75, 81, 66])]
    # d0 = 60 (second frame); 64, 56 and 68 are within 12 mm of it: jitter, no zoom. 75 starts
    # the zoom, and from then on every frame reports, also when d comes back near d0.
    assert [round(e.scale, 2) for _, e in run(frames, zoom_start_mm=12.0)] == [1.25, 1.35, 1.1]
    assert len(run(frames)) == 6


def test_no_zoom_from_a_start_spread_under_the_minimum():
    two = np.array([True, False, False, False, True])
    frames = [tips(33 * k, stretched=two, spread_mm=s) for k, s in
              enumerate([28, 28, 40, 60, 80])]
    assert run(frames) == []
    assert GestureConfig().zoom_min_spread_mm > GestureConfig().press_mm
    assert [round(e.scale, 2) for _, e in run(frames, zoom_min_spread_mm=20.0)] == [1.43, 2.14,
                                                                                 2.86]
    # Half-bent index and thumb closing from a click's ready spread (~50 mm): no zoom-out by
    # default; with the earlier 30 mm minimum they gave one.
    closing = [tips(33 * k, stretched=two, spread_mm=s) for k, s in enumerate([50, 50, 40, 30])]
    assert run(closing) == []
    assert [round(e.scale, 2) for _, e in run(closing, zoom_min_spread_mm=30.0)] == [0.8, 0.6]
    with pytest.raises(ValueError, match='zoom_start_mm'):
        GestureConfig(zoom_start_mm=-1.0)


def test_zoom_follows_its_two_tips_under_other_names():
    thumb_index = np.array([True, False, False, False, True])
    index_middle = np.array([True, True, False, False, False])

    def renamed(t_ms, spread_mm, jitter_mm=0.0):
        """The thumb named the middle finger: its tip where the thumb's would be."""
        f = tips(t_ms, stretched=index_middle, spread_mm=spread_mm, pair=(1, 0))
        f.tips_mm[1] += [jitter_mm, 0.0, 0.0]
        f.tips_mm[4] = f.tips_mm[0] + [0.0, 80.0, 0.0]
        return f

    spreads = [60, 60, 90, 95, 100, 105, 110, 115, 120]
    # Frames 3-8 name the thumb the middle finger, more frames than the grace of 2: the zoom
    # follows the two tips, which stay where the thumb and index were, and its start spread.
    frames = [tips(33 * k, stretched=thumb_index, spread_mm=s) if k < 3 else renamed(33 * k, s)
              for k, s in enumerate(spreads)]
    events = [e for _, e in run(frames, zoom_grace_frames=2, zoom_follow_mm=12.0)]
    assert [round(e.scale, 2) for e in events] == [1.5, 1.58, 1.67, 1.75, 1.83, 1.92, 2.0]
    assert events[0].fingers == (4, 0) and events[-1].fingers == (0, 1)
    # Without following, the renamed pair counts as unseen (frames 3 and 4) and then starts a
    # zoom of its own, from d0 = 110 mm (frame 6).
    events = [e for _, e in run(frames, zoom_grace_frames=2, zoom_follow_mm=0.0)]
    assert [round(e.scale, 2) for e in events] == [1.5, 1.05, 1.09]
    # A tip 20 mm from where the thumb was is another finger: no following either.
    frames = frames[:3] + [renamed(33 * k, s, jitter_mm=20.0)
                           for k, s in enumerate(spreads[3:], 3)]
    events = [e for _, e in run(frames, zoom_grace_frames=2, zoom_follow_mm=12.0)]
    assert [round(e.scale, 2) for e in events] == [1.5, 1.04, 1.08]
    with pytest.raises(ValueError, match='zoom_follow_mm'):
        GestureConfig(zoom_follow_mm=-1.0)


# ------------------------------------------------------------------- time, losses and settings
TWO = np.array([True, False, False, False, True])


def _kinds(events):
    return [(t, type(e).__name__) for t, e in events]


def test_no_gesture_carries_over_a_stall_of_the_stream():
    # Fingertips stop coming (rejected frames publish nothing, a camera stalls): the pinch's
    # first frame and one 10 s later are no 10 s hold, and a zoom does not resume from a start
    # spread taken 30 s before.
    assert run([tips(0, 10), tips(10_000, 10)]) == []
    assert _kinds(run([tips(0, 10), tips(10_000, 10), tips(10_033, 10), tips(10_099, 10)])) == [
        (10_099, 'ClickEvent')]
    zoom = [tips(33 * k, stretched=TWO, spread_mm=80) for k in range(4)]
    zoom += [tips(30_000 + 33 * k, stretched=TWO, spread_mm=160) for k in range(4)]
    assert all(round(e.scale, 2) == 1.0 for _, e in run(zoom))
    # Held over the gap, a pressed pinch is let go: a pinch a minute later clicks again.
    frames = [tips(33 * k, 10) for k in range(4)] + [tips(60_000 + 33 * k, 10) for k in range(4)]
    assert [t for t, _ in run(frames)] == [66, 60_066]


def test_stamps_out_of_order_repeated_or_from_another_frame():
    # A repeated frame is no second frame of the hold; a late one is skipped.
    assert run([tips(1000, 10), tips(1000, 10), tips(1000, 10)], min_hold_ms=0) == []
    assert _kinds(run([tips(0, 10), tips(66, 10), tips(33, 10), tips(99, 10)])) == [
        (66, 'ClickEvent')]
    # Time going back (a bag played again) starts afresh instead of blocking every click.
    frames = [tips(5_000, 80), tips(5_033, 10)] + [tips(100 + 33 * k, 10) for k in range(4)]
    assert [t for t, _ in run(frames)] == [166]
    # Unstamped frames (stamp 0) hold by frames.
    det = GestureDetector(GestureConfig(min_hold_frames=3))
    zero = [Fingertips(0, 'cam', tips(0, 10).tips_mm, ALL) for _ in range(3)]
    assert [type(e).__name__ for f in zero for e in det.update(f)] == ['ClickEvent']
    # Another camera's fingertips start afresh: no click confirmed across two frames.
    a, b = tips(0, 10), tips(40, 10)
    b.frame_id = 'other'
    assert run([a, b]) == []


def test_a_frame_or_two_without_the_hand_neither_clicks_twice_nor_ends_the_zoom():
    frames = [tips(33 * k, 10) for k in range(4)] + [None] + [tips(33 * k, 10)
                                                               for k in range(5, 9)]
    assert _kinds(run(frames)) == [(66, 'ClickEvent')]
    ring_lost = [tips(33 * k, 10) for k in range(9)]
    ring_lost[4].tips_mm[2] = np.nan                      # only the ring tip is not finite
    assert _kinds(run(ring_lost)) == [(66, 'ClickEvent')]
    # Longer than lost_grace_frames (2): released, and the pinch clicks again.
    frames = ([tips(33 * k, 10) for k in range(4)] + [None] * 3
              + [tips(33 * k, 10) for k in range(7, 11)])
    assert [t for t, _ in run(frames)] == [66, 297]
    # The zoom rides over a lost frame on the same start spread.
    zoom = [tips(33 * k, stretched=TWO, spread_mm=s) for k, s in enumerate([80, 80, 120])]
    zoom += [None, tips(132, stretched=TWO, spread_mm=160)]
    assert [(t, round(e.scale, 2)) for t, e in run(zoom)] == [(66, 1.5), (132, 2.0)]


def test_changing_zoom_min_frames_mid_zoom_keeps_its_start_spread():
    det = GestureDetector(GestureConfig(zoom_median_frames=1, zoom_start_mm=0.0))
    scales = []
    for k, s in enumerate([80, 80, 100, 120, 140, 160]):
        if k == 3:
            det.config = GestureConfig(zoom_median_frames=1, zoom_start_mm=0.0,
                                       zoom_min_frames=10)
        scales += [round(e.scale, 2) for e in det.update(tips(33 * k, stretched=TWO,
                                                                spread_mm=s))]
    assert scales == [1.25, 1.5, 1.75, 2.0]


def test_zoom_median_covers_the_last_frames_seen_or_not():
    thumb_only = np.array([False, False, False, False, True])
    frames = [tips(33 * k, stretched=TWO if s else thumb_only, spread_mm=s or 50)
              for k, s in enumerate([140, 140, 140, None, None, 100])]
    events = run(frames, zoom_median_frames=3, zoom_start_mm=0.0)
    # The last three frames hold one spread (100): the median is that, not 120.
    assert events[-1][1].spread_mm == pytest.approx(100.0)


@pytest.mark.parametrize('change', [
    {'zoom_min_spread_mm': 0.0}, {'zoom_min_spread_mm': float('nan')},
    {'min_hold_ms': float('nan')}, {'min_hold_frames': 1.5}, {'zoom_median_frames': 2.5},
    {'zoom_grace_frames': True}, {'max_gap_ms': 0.0}, {'lost_grace_frames': -1},
])
def test_config_refuses_values_that_would_disable_or_break_a_gesture(change):
    with pytest.raises(ValueError):
        GestureConfig(**change)


@pytest.mark.parametrize('value, message', [
    (50.0, 'press_mm < release_mm'),           # two values that disagree
    (30, 'press_mm'),                          # an int for a float parameter (rclpy refuses it)
])
def test_gestures_node_with_bad_start_up_parameters_stops_with_one_line(monkeypatch, capsys,
                                                                        value, message):
    from rclpy.parameter import Parameter

    node_class = gestures_node.GesturesNode
    monkeypatch.setattr(gestures_node, 'GesturesNode', lambda: node_class(
        factory=F, parameter_overrides=[Parameter('press_mm', value=value)]))
    assert gestures_node.main([]) == 1
    err = capsys.readouterr().err
    assert err.count('\n') == 1 and 'ihpe_ros gestures: error' in err and message in err
    assert 'Traceback' not in err
