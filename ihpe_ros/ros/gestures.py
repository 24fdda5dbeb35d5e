# Copyright 2026 The ihpe_ros authors. Licensed under the Apache License, Version 2.0.
"""Click and zoom gestures from the ``hand/fingertips`` markers, without rclpy.

Gestures
--------
**click** — a thumb–index pinch. The pinch *presses* once the thumb-tip to index-tip distance has
stayed below ``press_mm`` (default 25 mm) for at least ``min_hold_frames`` consecutive frames
(default 2) **and** ``min_hold_ms`` (default 60 ms, by the frames' stamps); it *releases* when the
distance rises above ``release_mm`` (default 45 mm) or the hand is lost for more than
``lost_grace_frames`` frames in a row (default 2; a pinch not yet pressed starts over at the first
lost frame). One click event is emitted at the press (the stamp of the frame that confirmed it);
no new click until released (hysteresis).

**Time** — the frames' stamps are the clock. A frame more than ``max_gap_ms`` (default 500 ms, the
markers' lifetime) after or before the last one, or from another ``frame_id``, starts afresh: no
pinch or zoom carries over a stalled stream or a bag played again. A frame not newer than the last
(a repeat, a late one) is skipped. Unstamped frames (stamp 0) hold by frames only.

**zoom** — the change of spread between two stretched fingertips: thumb+index, or index+middle,
while exactly that pair is stretched and the other three fingers are folded (so an open hand or a
wave is no zoom). The spread ``d`` is the median of the pair's measurements in the last
``zoom_median_frames`` frames (default 3), so that one bad fingertip does not jump the scale. The
zoom starts once the pair has been held ``zoom_min_frames`` frames (default 2); its start spread
``d0`` is ``d`` then (by default the mean of the first two measurements; a ``zoom_min_frames`` of 3
or more makes it a median too, at the cost of a later start, which measured worse on the sample
sequences). The zoom shows once ``d`` has moved at least ``zoom_start_mm`` (default 12 mm) away
from ``d0``, as touch screens wait for a pinch to move beyond a slop before they zoom, so that
fingertip jitter of a still pair is no zoom; from then on every frame with the pose held emits
``scale = d / d0``. No zoom starts from ``d0 < zoom_min_spread_mm`` (default 60 mm: two tips that
close are a pinch on its way, not a zoom; the tracker takes the half-bent index and thumb of a
click's ready pose, ~50 mm apart, for stretched now and then, and they close to press). A frame
where the pair is not seen (the tracker misses or misnames a finger now and then; once a zoom runs,
a frame showing the other pair, or a thumb-index distance under ``press_mm`` not yet held long
enough to press, counts as such a frame, and so does a frame without the hand) emits nothing but
keeps the zoom for up to ``zoom_grace_frames`` such frames in a row (default 5, 167 ms at 30 Hz);
after more, when a pinch presses or the hand is lost for more than ``lost_grace_frames``, the zoom
ends. No zoom during a pinch. The finger names follow the
baseline, which swaps fingers now and then (a thumb taken for the middle finger): once a zoom runs,
a frame showing the other pair with both tips within ``zoom_follow_mm`` (default 12 mm) of the
running pair's last tips, in either order, is the same two fingers, and the zoom goes on with them
under the new names.

Published by the gestures node (and ``ihpe-ros replay --gestures``), stamped with the fingertips'
header (the input depth image's stamp and frame):

==================  ==============================  =========================================
topic               type                            content
==================  ==============================  =========================================
``gestures/click``  ``geometry_msgs/PointStamped``  midpoint of thumb and index tips, metres
``gestures/zoom``   ``geometry_msgs/Vector3Stamped``  x = scale d/d0, y = spread d (m), z = d0 (m)
==================  ==============================  =========================================
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from ihpe_ros.joints import FINGER_NAMES

__all__ = ['GESTURE_TOPICS', 'ClickEvent', 'Fingertips', 'GestureConfig', 'GestureDetector',
           'ZoomEvent', 'decode_fingertips', 'event_message']

INDEX, MIDDLE, RING, LITTLE, THUMB = range(5)
ZOOM_PAIRS = ((THUMB, INDEX), (INDEX, MIDDLE))


@dataclass
class Fingertips:
    """One frame of fingertips: ``tips_mm`` (5, 3) float64 mm, ``stretched`` (5,) bool."""

    stamp_ns: int
    frame_id: str
    tips_mm: np.ndarray
    stretched: np.ndarray


@dataclass
class ClickEvent:
    stamp_ns: int
    frame_id: str
    position_mm: np.ndarray


@dataclass
class ZoomEvent:
    stamp_ns: int
    frame_id: str
    scale: float
    spread_mm: float
    start_spread_mm: float
    fingers: tuple[int, int] = field(default=(THUMB, INDEX))


@dataclass
class GestureConfig:
    """Thresholds (the gestures node's parameters of the same names)."""

    press_mm: float = 25.0
    release_mm: float = 45.0
    min_hold_frames: int = 2
    min_hold_ms: float = 60.0
    zoom_min_frames: int = 2
    zoom_min_spread_mm: float = 60.0
    zoom_grace_frames: int = 5
    zoom_median_frames: int = 3
    zoom_start_mm: float = 12.0
    zoom_follow_mm: float = 12.0
    lost_grace_frames: int = 2
    max_gap_ms: float = 500.0

    def __post_init__(self) -> None:
        for name, value in vars(self).items():
            kind = type(getattr(GestureConfig, name))
            if kind is int and (isinstance(value, bool) or not isinstance(value, int)):
                raise ValueError(f'{name} must be a whole number, got {value!r}')
            if kind is float and (isinstance(value, bool) or not isinstance(value, (int, float))
                                  or not math.isfinite(value)):
                raise ValueError(f'{name} must be a finite number, got {value!r}')
        if not 0 < self.press_mm < self.release_mm:
            raise ValueError(f'need 0 < press_mm < release_mm, got {self.press_mm!r}, '
                             f'{self.release_mm!r}')
        if (self.min_hold_frames < 1 or self.zoom_min_frames < 1 or self.min_hold_ms < 0
                or self.zoom_grace_frames < 0 or self.zoom_median_frames < 1
                or self.zoom_start_mm < 0 or self.zoom_follow_mm < 0
                or self.lost_grace_frames < 0):
            raise ValueError('min_hold_frames, zoom_min_frames and zoom_median_frames must be '
                             '>= 1, min_hold_ms, zoom_grace_frames, zoom_start_mm, '
                             'zoom_follow_mm and lost_grace_frames >= 0')
        if self.zoom_min_spread_mm <= 0 or self.max_gap_ms <= 0:
            raise ValueError('zoom_min_spread_mm and max_gap_ms must be > 0')


def decode_fingertips(marker_array: Any) -> Fingertips | None:
    """Read a ``hand/fingertips`` MarkerArray (rclpy or rosbags) as the tracker encodes it.

    Returns None when there is no hand (markers with action DELETE or ``':none'`` text), the
    array is not a fingertips array, or a tip's position is not finite.
    """
    tips = np.zeros((5, 3))
    stretched = np.zeros(5, bool)
    seen = np.zeros(5, bool)
    stamp_ns, frame_id = 0, ''
    for marker in getattr(marker_array, 'markers', []):
        if marker.ns != 'fingertips' or not 0 <= marker.id < 5:
            continue
        name, _, state = str(marker.text).partition(':')
        if marker.action != 0 or state == 'none':
            return None
        finger = int(marker.id)
        if name and name != FINGER_NAMES[finger]:
            continue
        p = marker.pose.position
        tips[finger] = (p.x * 1000.0, p.y * 1000.0, p.z * 1000.0)
        stretched[finger] = state == 'stretched'
        seen[finger] = True
        stamp = marker.header.stamp
        stamp_ns = int(stamp.sec) * 1_000_000_000 + int(stamp.nanosec)
        frame_id = marker.header.frame_id
    if not seen.all() or not np.isfinite(tips).all():
        return None
    return Fingertips(stamp_ns, frame_id, tips, stretched)


class GestureDetector:
    """Stateful click/zoom detector; feed it one :class:`Fingertips` (or None) per frame."""

    def __init__(self, config: GestureConfig | None = None) -> None:
        self.config = config or GestureConfig()
        self.reset()

    def reset(self) -> None:
        """Forget every gesture in progress and the last frame's stamp and frame."""
        self._last: tuple[int, str] | None = None
        self._forget_gestures()

    def _forget_gestures(self) -> None:
        """Forget every gesture in progress (the last frame's stamp and frame stay)."""
        self.pressed = False
        self._pinch_frames = 0
        self._pinch_start_ns = 0
        self._lost = 0
        self._end_zoom()

    def _end_zoom(self) -> None:
        self._zoom_pair: tuple[int, int] | None = None
        self._zoom_frames = 0
        self._zoom_d0: float | None = None
        self._zoom_missed = 0
        self._zoom_tick = 0
        self._zoom_spreads: list[tuple[int, float]] = []     # (tick, spread mm)
        self._zoom_started = False
        self._zoom_tips: np.ndarray | None = None

    def _zoom_pair_of(self, stretched: np.ndarray) -> tuple[int, int] | None:
        for pair in ZOOM_PAIRS:
            if stretched[list(pair)].all() and stretched.sum() == 2:
                return pair
        return None

    def update(self, tips: Fingertips | None) -> list[ClickEvent | ZoomEvent]:
        """Advance by one frame; return the events it produces (often none).

        A frame without a hand (None), or without finite thumb and index tips, is a lost
        frame: a pinch being held and a zoom survive ``lost_grace_frames`` of them in a row; a
        pinch not yet pressed starts over. Frames in time (:meth:`_in_time`): one more than
        ``max_gap_ms`` after the last, from another frame, or back in time by more than that
        starts afresh; one not newer than the last (a repeat, a late arrival) is skipped.
        """
        if tips is not None and not self._in_time(tips):
            return []
        if tips is None or not np.isfinite(tips.tips_mm[[THUMB, INDEX]]).all():
            return self._lost_frame()
        self._lost = 0
        cfg = self.config
        events: list[ClickEvent | ZoomEvent] = []
        thumb, index = tips.tips_mm[THUMB], tips.tips_mm[INDEX]
        pinch = float(np.linalg.norm(thumb - index))
        if self.pressed:
            if pinch > cfg.release_mm:
                self.pressed = False
                self._pinch_frames = 0
        elif pinch < cfg.press_mm:
            if self._pinch_frames == 0:
                self._pinch_start_ns = tips.stamp_ns
            self._pinch_frames += 1
            # (Unstamped frames, stamp 0, hold by frames only.)
            held_ms = (tips.stamp_ns - self._pinch_start_ns) / 1e6
            if self._pinch_frames >= cfg.min_hold_frames and (
                    held_ms >= cfg.min_hold_ms or tips.stamp_ns == 0):
                self.pressed = True
                events.append(ClickEvent(tips.stamp_ns, tips.frame_id, (thumb + index) / 2))
        else:
            self._pinch_frames = 0
        return events + self._zoom_step(tips)

    def _in_time(self, tips: Fingertips) -> bool:
        """Whether to take the frame, after starting afresh when it breaks the timeline.

        Resets on another ``frame_id``, or a stamp more than ``max_gap_ms`` after or before the
        last one (a stalled camera, a bag played again); skips a frame not newer than the last
        by less than that (a repeat, a late one). Unstamped frames (0) are always taken.
        """
        last, self._last = self._last, (tips.stamp_ns, tips.frame_id)
        if last is None or tips.stamp_ns == 0:
            return True
        step_ms = (tips.stamp_ns - last[0]) / 1e6
        if tips.frame_id != last[1] or abs(step_ms) > self.config.max_gap_ms:
            self._forget_gestures()
            return True
        if step_ms <= 0:
            self._last = last
            return False
        return True

    def _lost_frame(self) -> list:
        """A frame without the hand (see :meth:`update`); no events."""
        self._lost += 1
        if self._lost > self.config.lost_grace_frames:
            self._forget_gestures()
            return []
        if not self.pressed:
            self._pinch_frames = 0
        if self._zoom_pair is not None and not self._zoom_miss():
            self._end_zoom()
        return []

    def _zoom_miss(self) -> bool:
        """Count a frame without the zoom pair against the grace; False once it is used up."""
        if self._zoom_missed >= self.config.zoom_grace_frames:
            return False
        self._zoom_missed += 1
        self._zoom_tick += 1
        self._age_spreads()
        return True

    def _age_spreads(self) -> None:
        """Keep the spreads of the last ``zoom_median_frames`` frames, seen or not."""
        oldest = self._zoom_tick - self.config.zoom_median_frames
        self._zoom_spreads = [(t, d) for t, d in self._zoom_spreads if t > oldest]

    def _zoom_step(self, tips: Fingertips) -> list[ZoomEvent]:
        """The zoom's share of :meth:`update`, after the pinch state is updated."""
        cfg = self.config
        start = cfg.zoom_min_frames
        # No zoom while pressed; a pinch not yet pressed is a frame without the pair.
        pinch_pending = not self.pressed and self._pinch_frames > 0
        pair = (None if self.pressed or pinch_pending
                else self._zoom_pair_of(np.asarray(tips.stretched, bool)))
        if pair is not None and not np.isfinite(tips.tips_mm[list(pair)]).all():
            pair = None
        running = (self._zoom_pair is not None and self._zoom_frames > start
                   and self._zoom_d0 is not None and self._zoom_d0 >= cfg.zoom_min_spread_mm)
        if (running and pair is not None and pair != self._zoom_pair
                and self._same_tips(tips.tips_mm[list(pair)], cfg.zoom_follow_mm)):
            # The same two fingertips under other names (the naming follows the baseline, which
            # swaps fingers now and then): the zoom goes on with them.
            self._zoom_pair = pair
        unseen = pair is None or (running and pair != self._zoom_pair)
        if unseen and not self.pressed and self._zoom_pair is not None and self._zoom_miss():
            return []
        self._zoom_missed = 0
        if pair is None or pair != self._zoom_pair:
            self._end_zoom()
            self._zoom_pair = pair
        if pair is None:
            return []
        self._zoom_tips = tips.tips_mm[list(pair)].copy()
        self._zoom_tick += 1
        measured = float(np.linalg.norm(tips.tips_mm[pair[0]] - tips.tips_mm[pair[1]]))
        self._zoom_spreads.append((self._zoom_tick, measured))
        self._age_spreads()
        spread = float(np.median([d for _, d in self._zoom_spreads]))
        self._zoom_frames += 1
        if self._zoom_d0 is None and self._zoom_frames >= start:
            self._zoom_d0 = spread
        if (self._zoom_d0 is not None and self._zoom_frames > start
                and self._zoom_d0 >= cfg.zoom_min_spread_mm):
            # The zoom shows once the spread has moved zoom_start_mm from d0 (then every frame).
            self._zoom_started = (self._zoom_started
                                  or abs(spread - self._zoom_d0) >= cfg.zoom_start_mm)
        if self._zoom_started:
            return [ZoomEvent(tips.stamp_ns, tips.frame_id, spread / self._zoom_d0, spread,
                              self._zoom_d0, pair)]
        return []

    def _same_tips(self, tips_mm: np.ndarray, within_mm: float) -> bool:
        """Whether two tips ``(2, 3)`` mm are the zoom pair's last ones, in either order."""
        last = self._zoom_tips
        if within_mm <= 0 or last is None:
            return False
        straight = max(np.linalg.norm(tips_mm[0] - last[0]), np.linalg.norm(tips_mm[1] - last[1]))
        crossed = max(np.linalg.norm(tips_mm[0] - last[1]), np.linalg.norm(tips_mm[1] - last[0]))
        return bool(min(straight, crossed) <= within_mm)


def event_message(factory: Any, event: ClickEvent | ZoomEvent) -> tuple[str, Any]:
    """(relative topic, message) for an event, built with a message factory."""
    from ihpe_ros.ros.messages import Stamp, header

    head = header(factory, Stamp.from_ns(event.stamp_ns, event.frame_id))
    if isinstance(event, ClickEvent):
        p = np.asarray(event.position_mm, float) / 1000.0
        point = factory.new('geometry_msgs/msg/Point', x=float(p[0]), y=float(p[1]),
                            z=float(p[2]))
        return 'gestures/click', factory.new('geometry_msgs/msg/PointStamped', header=head,
                                             point=point)
    vec = factory.new('geometry_msgs/msg/Vector3', x=float(event.scale),
                      y=event.spread_mm / 1000.0, z=event.start_spread_mm / 1000.0)
    return 'gestures/zoom', factory.new('geometry_msgs/msg/Vector3Stamped', header=head,
                                        vector=vec)


GESTURE_TOPICS = {'gestures/click': 'geometry_msgs/msg/PointStamped',
                  'gestures/zoom': 'geometry_msgs/msg/Vector3Stamped'}
