# Copyright 2026 The ihpe_ros authors. Licensed under the Apache License, Version 2.0.
"""The tracker node's logic without rclpy: shared by ``tracker_node`` (live) and ``replay`` (bags).

* **Newest frame wins** (live): the image callback calls :meth:`TrackerCore.offer`, which only
  stores the message (replacing, and counting as *dropped*, an unprocessed older one) and returns;
  the worker calls :meth:`TrackerCore.process_pending`, which processes the newest frame only.
  Latency is therefore bounded by about one frame's processing time, whatever the camera rate.
  Replay calls :meth:`TrackerCore.process` on every frame (nothing is dropped).
* **camera_info cache**: :meth:`TrackerCore.on_camera_info` keeps the camera of the last valid
  CameraInfo (:class:`~ihpe_ros.ros.image_codec.CameraModel`): a frame of its ``roi`` window's
  size gets the window's camera, others the calibrated one, scaled when the sizes differ by one
  common factor (a binned or decimated stream).
* **Rejections** are counted per reason (:data:`REJECT_REASONS`) and reported by the optional
  ``log(reason, text)`` callback; no exception escapes :meth:`process` / :meth:`on_camera_info`.
* **Diagnostics**: :meth:`TrackerCore.diagnostics` builds a ``diagnostic_msgs/DiagnosticArray``
  with rate, latency, processing time, drops and rejections per reason since the last call.
* **Smoothing**: an optional One Euro filter on the joints (reset when the hand is lost).

Frames that are rejected produce no output messages; a frame without a hand produces the "no hand"
messages described in :mod:`ihpe_ros.ros.messages`.
"""

from __future__ import annotations

import dataclasses
import math
import threading
import time
from collections import Counter
from dataclasses import dataclass, field
from typing import Any, Callable

import numpy as np

from ihpe_ros.camera import Intrinsics
from ihpe_ros.errors import IhpeError, ImageDecodeError, IntrinsicsError
from ihpe_ros.joints import NUM_FINGERS, NUM_JOINTS
from ihpe_ros.overlay import render_overlay
from ihpe_ros.result import TrackResult
from ihpe_ros.ros import messages as msgs
from ihpe_ros.ros.image_codec import (
    DECODE_REASONS,
    CameraModel,
    camera_model_from_camera_info,
    decode_depth,
)
from ihpe_ros.ros.messages import MessageFactory, Stamp
from ihpe_ros.ros.smoothing import OneEuroFilter

__all__ = ['REJECT_REASONS', 'CoreStats', 'FrameOutput', 'NodeConfig', 'TrackerCore']

#: Why a frame (or a CameraInfo) can be rejected; the keys of ``CoreStats.rejected``.
REJECT_REASONS = DECODE_REASONS + (
    'header',                # the image has no usable header
    'no_camera_info',        # no valid CameraInfo received yet
    'camera_info',           # a CameraInfo message with unusable K/P or size (the message)
    'camera_info_mismatch',  # CameraInfo size does not match the image and is no scaled version
    'tracker_error',         # the tracker raised (a bug; logged)
    'output_error',          # building the output messages failed (a bug; logged)
    'deserialize',           # replay only: the image's CDR in the bag does not deserialise
)

DIAGNOSTIC_NAME = 'ihpe_ros: hand tracker'
OK, WARN, ERROR = 0, 1, 2


@dataclass
class NodeConfig:
    """Settings of :class:`TrackerCore`: the node's parameters of the same names, in ROS units.

    :func:`default_tracker_factory` turns the tracking ones into the tracker's own
    :class:`ihpe_ros.tracker.TrackerConfig` (mm, per-stage parameter objects).
    """

    publish_debug_image: bool = False
    smoothing: bool = False
    smoothing_min_cutoff: float = 1.0
    smoothing_beta: float = 0.01
    smoothing_d_cutoff: float = 1.0
    model_dir: str = ''
    min_depth_m: float = 0.15
    max_depth_m: float = 1.2
    refine: bool = True
    verify_fingers: bool = True
    learned_naming: bool = True
    cascade_starts: int = 1
    vote_radius_mm: float = 10.0
    max_width: int = 400
    min_focal_px: float = 120.0
    depth_unit_mm: float = 1.0

    @classmethod
    def from_parameters(cls, values: dict[str, Any]) -> NodeConfig:
        """The config of the node's parameters ``values`` (name -> value, typed as the node
        declares them; names that are not fields, such as ``queue_depth``, are the node's own
        and left out; missing ones take their defaults)."""
        fields = {f.name for f in dataclasses.fields(cls)}
        return cls(**{name: value for name, value in values.items() if name in fields})

    def __post_init__(self) -> None:
        if not (math.isfinite(self.depth_unit_mm) and self.depth_unit_mm > 0):
            raise ValueError(f'depth_unit_mm must be a finite number > 0, got '
                             f'{self.depth_unit_mm!r}')
        if not self.min_depth_m < self.max_depth_m:
            # (Each has its range; a window the wrong way round would find no hand, silently.)
            raise ValueError(f'min_depth_m ({self.min_depth_m!r}) must be below max_depth_m '
                             f'({self.max_depth_m!r})')


@dataclass
class CoreStats:
    """Counters since start (``rejected``: reason -> count)."""

    received: int = 0
    processed: int = 0
    dropped: int = 0
    hands: int = 0
    camera_infos: int = 0
    rejected: Counter = field(default_factory=Counter)

    @property
    def rejected_total(self) -> int:
        """Rejected depth frames (unusable CameraInfo messages are not frames)."""
        return _frames_rejected(self.rejected)


def _frames_rejected(rejected: Counter) -> int:
    """The depth frames among the rejections (all reasons but ``camera_info``)."""
    return sum(rejected.values()) - rejected['camera_info']


@dataclass
class FrameOutput:
    """The messages for one processed frame, and what they were made from."""

    stamp: Stamp
    result: TrackResult
    depth_mm: np.ndarray
    intrinsics: Intrinsics
    joints: Any
    fingertips: Any
    skeleton: Any
    debug_image: Any = None
    processing_ms: float = 0.0


def default_tracker_factory(config: NodeConfig) -> Any:
    """Create the real tracker with the node's settings (``ihpe_ros.tracker`` imported lazily)."""
    try:
        from ihpe_ros import tracker as tracking
        from ihpe_ros.segmentation import SegmentationParams
        from ihpe_ros.voting import VotingParams
    except ImportError as err:
        raise IhpeError(f'the hand tracker (ihpe_ros.tracker) cannot be imported: {err}') from err
    settings = tracking.TrackerConfig(
        segmentation=SegmentationParams(min_depth_mm=1000.0 * config.min_depth_m,
                                        max_depth_mm=1000.0 * config.max_depth_m),
        voting=VotingParams(radius_mm=config.vote_radius_mm), refine=config.refine,
        verify_fingers=config.verify_fingers, learned_naming=config.learned_naming,
        cascade_starts=config.cascade_starts, max_width=config.max_width,
        min_focal_px=config.min_focal_px)
    return tracking.HandTracker(model_dir=config.model_dir or None, config=settings)


class _Window:
    """Per-diagnostics-period figures."""

    def __init__(self, start_ns: int | None) -> None:
        self.start_ns = start_ns
        self.processed = 0
        self.latency_ms: list[float] = []
        self.processing_ms: list[float] = []
        self.rejected: Counter = Counter()
        self.dropped = 0


@dataclass
class _Period:
    """One closed diagnostics period: its window, its figures, and the totals at its end."""

    window: _Window
    rate_hz: float                # frames processed per second of the window
    latency_ms: np.ndarray        # (n,) float64, one per processed frame; (1,) 0.0 if none
    processing_ms: np.ndarray     # (n,) float64, as latency_ms
    totals: dict[str, int]        # counters since start: frames_received ... camera_infos
    rejected: dict[str, int]      # rejections since start, reason -> count
    have_info: bool               # a valid CameraInfo has been received


def _rate_hz(window: _Window, now_ns: int) -> float:
    """Frames processed per second between the window's start and ``now_ns`` (0 if no span)."""
    span_s = (int(now_ns) - window.start_ns) / 1e9 if window.start_ns is not None else 0.0
    return window.processed / span_s if span_s > 0 else 0.0


def _samples_or_zero(samples: list[float]) -> np.ndarray:
    """The samples as an (n,) float64 array, or a single 0.0 when there are none."""
    return np.asarray(samples) if samples else np.zeros(1)


def _key_values(period: _Period) -> dict[str, str]:
    """The status's key -> value strings: the window's figures, the totals, the reasons."""
    window, lat, proc = period.window, period.latency_ms, period.processing_ms
    values = {
        'rate_hz': f'{period.rate_hz:.2f}', 'latency_ms_mean': f'{lat.mean():.2f}',
        'latency_ms_max': f'{lat.max():.2f}', 'processing_ms_mean': f'{proc.mean():.2f}',
        'processing_ms_max': f'{proc.max():.2f}',
        'window_frames_processed': str(window.processed),
        'window_frames_dropped': str(window.dropped),
        'window_frames_rejected': str(_frames_rejected(window.rejected)),
        'window_camera_infos_rejected': str(window.rejected['camera_info']),
    }
    values.update({k: str(v) for k, v in period.totals.items()})
    for reason in REJECT_REASONS:
        values[f'rejected.{reason}'] = str(period.rejected.get(reason, 0))
    return values


def _status_level(period: _Period) -> int:
    """The status level of the period: ERROR, WARN or OK.

    ERROR after a tracker or output error in the window; WARN without a valid CameraInfo, after
    any other rejection or when no frame was processed; OK otherwise.
    """
    rejected = period.window.rejected
    if rejected['tracker_error'] + rejected['output_error']:
        return ERROR
    if not period.have_info or sum(rejected.values()) or not period.window.processed:
        return WARN
    return OK


def _status_message(period: _Period) -> str:
    """The status's one-line summary: rate, latency, drops, rejections and what is missing."""
    window = period.window
    frame_reasons = {k: v for k, v in window.rejected.items() if k != 'camera_info' and v}
    message = (f'{period.rate_hz:.1f} Hz, latency {period.latency_ms.mean():.1f} ms, '
               f'{window.dropped} dropped, {sum(frame_reasons.values())} rejected')
    if frame_reasons:
        message += ' (' + ', '.join(f'{k}: {v}' for k, v in sorted(frame_reasons.items())) + ')'
    if window.rejected['camera_info']:
        message += f', {window.rejected["camera_info"]} unusable camera_info'
    if not period.have_info:
        message += ', waiting for camera_info'
    if not (window.processed or window.dropped or frame_reasons):
        message += ', no depth frames in this period'
    return message


class TrackerCore:
    """Node logic shared by the live node and replay.

    Parameters
    ----------
    factory : MessageFactory
        Builds the output messages (rosbags' classes in replay/tests, rclpy's in the node).
    tracker : object with ``track_mm(depth_mm, intrinsics) -> TrackResult``, optional
        Default: :func:`default_tracker_factory` of ``config``, created on first use or by
        :meth:`ensure_tracker`. It receives depth as (H, W) float32 mm, 0 = invalid.
    config : NodeConfig, optional
    log : callable(reason: str, text: str), optional
        Told about every rejection and error (the node logs it throttled).
    tracker_factory : callable(NodeConfig) -> tracker, optional
        Used instead of :func:`default_tracker_factory` when ``tracker`` is None.
    diagnostic_name : str
        The ``DiagnosticStatus`` name; the node gives ``'<its full name>: hand tracker'`` (the
        diagnostic_updater convention), so that namespaced trackers stay apart.
    """

    def __init__(self, factory: MessageFactory, tracker: Any = None,
                 config: NodeConfig | None = None,
                 log: Callable[[str, str], None] | None = None,
                 tracker_factory: Callable[[NodeConfig], Any] | None = None,
                 diagnostic_name: str = DIAGNOSTIC_NAME) -> None:
        self.factory = factory
        self.config = config or NodeConfig()
        self._tracker = tracker
        self._tracker_factory = tracker_factory or default_tracker_factory
        self._log = log
        self.diagnostic_name = diagnostic_name
        self._lock = threading.Lock()
        self._pending: tuple[Any, int] | None = None
        self.camera_info: CameraModel | None = None
        self._camera_note = ''                  # the last roi/binning note logged
        self.stats = CoreStats()
        self._window = _Window(None)
        self._filter: OneEuroFilter | None = None
        self._smoothing: tuple | None = None       # the settings the filter was made with
        self._smoothed_frame_id: str | None = None  # the frame the filter's state is in
        self.configure(self.config)

    # -- setup -------------------------------------------------------------------------------
    def configure(self, config: NodeConfig) -> None:
        """Apply (new) settings; a changed smoothing setting restarts the filter (any other
        change keeps it and its state)."""
        old, self.config = self._smoothing, config
        self._smoothing = (config.smoothing, config.smoothing_min_cutoff, config.smoothing_beta,
                           config.smoothing_d_cutoff)
        if self._smoothing == old:
            return
        if config.smoothing:
            self._filter = OneEuroFilter(config.smoothing_min_cutoff, config.smoothing_beta,
                                         config.smoothing_d_cutoff)
        else:
            self._filter = None

    def ensure_tracker(self) -> Any:
        """Create the tracker now if needed (so model errors show at start-up) and return it."""
        if self._tracker is None:
            self._tracker = self._tracker_factory(self.config)
        return self._tracker

    # -- inputs ------------------------------------------------------------------------------
    def _reject(self, reason: str, text: str) -> None:
        with self._lock:
            self.stats.rejected[reason] += 1
            self._window.rejected[reason] += 1
        if self._log is not None:
            self._log(reason, text)

    def on_camera_info(self, msg: Any) -> None:
        """Cache the camera of a ``sensor_msgs/CameraInfo``; bad ones are counted, ignored."""
        try:
            model = camera_model_from_camera_info(msg)
        except IntrinsicsError as err:
            self._reject('camera_info', f'ignoring CameraInfo: {err}')
            return
        except Exception as err:  # noqa: BLE001 - a malformed message must not kill the node
            self._reject('camera_info', f'ignoring malformed CameraInfo: {err!r}')
            return
        with self._lock:
            self.camera_info = model
            self.stats.camera_infos += 1
        self._note_camera(model)

    def prime_camera_info(self, msg: Any) -> bool:
        """Take the camera of a CameraInfo before the stream starts, counting nothing.

        Replay gives the bag's first usable CameraInfo this way, for the frames recorded before
        it; the main pass then counts every CameraInfo once. Returns whether it was usable.
        """
        try:
            model = camera_model_from_camera_info(msg)
        except Exception:  # noqa: BLE001 - unusable: the main pass counts and reports it
            return False
        with self._lock:
            self.camera_info = model
        return True

    def _note_camera(self, model: CameraModel) -> None:
        """Log (once per distinct note, not counted) that a CameraInfo's roi/binning is ignored."""
        if model.note and model.note != self._camera_note and self._log is not None:
            self._log('camera_info_roi', f'CameraInfo: {model.note}; frames are matched to its '
                                         f'{model.describe()} size')
        self._camera_note = model.note

    def reject_undecodable(self, what: str, err: Exception) -> None:
        """Count a message that could not be deserialised (replay: rosbags failed on its CDR).

        ``what`` is ``'image'`` (a depth frame: received and rejected as ``deserialize``) or
        ``'camera_info'``. The live node never sees these: rclpy drops them before the callback.
        """
        if what == 'image':
            with self._lock:
                self.stats.received += 1
            self._reject('deserialize', f'undecodable depth image: {err!r}')
        else:
            self._reject('camera_info', f'undecodable CameraInfo: {err!r}')

    def offer(self, msg: Any, now_ns: int | None = None) -> bool:
        """Store ``msg`` as the newest frame (live path). Returns True if an older one was dropped.

        Never processes anything, so it returns at once.
        """
        now_ns = time.monotonic_ns() if now_ns is None else int(now_ns)
        with self._lock:
            self.stats.received += 1
            dropped = self._pending is not None
            if dropped:
                self.stats.dropped += 1
                self._window.dropped += 1
            self._pending = (msg, now_ns)
        return dropped

    def has_pending(self) -> bool:
        with self._lock:
            return self._pending is not None

    def process_pending(self, now_ns: int | None = None) -> FrameOutput | None:
        """Process the newest stored frame, if any (live path)."""
        with self._lock:
            pending, self._pending = self._pending, None
        if pending is None:
            return None
        return self._process(pending[0], now_ns)

    def process(self, msg: Any, now_ns: int | None = None) -> FrameOutput | None:
        """Process one frame now (replay path: every frame, no dropping).

        Parameters
        ----------
        msg : sensor_msgs/Image
        now_ns : int, optional
            The current time on the clock of the image stamps (node clock; bag time in replay),
            for the latency figure. Default: no clock; the latency is then the processing time
            alone (replay, where the bag's log times are not this process's clock).

        Returns
        -------
        FrameOutput, or None when the frame was rejected (counted; see ``stats.rejected``).
        """
        with self._lock:
            self.stats.received += 1
        return self._process(msg, now_ns)

    # -- processing --------------------------------------------------------------------------
    def _intrinsics_for(self, depth: np.ndarray) -> Intrinsics | None:
        model = self.camera_info
        if model is None:
            self._reject('no_camera_info', 'no valid CameraInfo received yet; skipping frame')
            return None
        h, w = depth.shape
        intrinsics = model.for_image(w, h)
        if intrinsics is None:
            self._reject('camera_info_mismatch', f'CameraInfo is {model.describe()} but the '
                                                 f'image is {w}x{h}; skipping frame')
        return intrinsics

    def _sanitise(self, result: Any) -> TrackResult:
        if not isinstance(result, TrackResult):
            raise TypeError(f'tracker returned {type(result).__name__}, expected TrackResult')
        if not result.hand:
            return result
        joints = np.asarray(result.joints_mm, dtype=np.float32)
        if joints.shape != (NUM_JOINTS, 3) or not np.isfinite(joints).all():
            return TrackResult.no_hand('tracker returned non-finite joints', result.timings_ms)
        stretched = np.asarray(result.stretched, dtype=bool).reshape(-1)
        if stretched.size != NUM_FINGERS:
            stretched = np.zeros(NUM_FINGERS, bool)
        result.joints_mm, result.stretched = joints, stretched
        return result

    def _smooth(self, result: TrackResult, stamp: Stamp) -> TrackResult:
        # One read of the filter: rclpy runs parameter changes (configure) in another callback
        # group, so it may be replaced or removed while a frame is being processed.
        smoother = self._filter
        if smoother is None:
            return result
        if not result.hand or stamp.frame_id != self._smoothed_frame_id:
            # (Another camera's joints are not blended into this one's.)
            smoother.reset()
            self._smoothed_frame_id = stamp.frame_id
        if not result.hand:
            return result
        if stamp.ns == 0:       # unstamped: no time to filter over
            return result
        result.joints_mm = smoother(result.joints_mm, stamp.ns * 1e-9).astype(np.float32)
        return result

    def _process(self, msg: Any, now_ns: int | None) -> FrameOutput | None:
        start = time.perf_counter()
        try:
            stamp = Stamp.of(msg)
        except Exception as err:  # noqa: BLE001
            self._reject('header', f'image without a usable header: {err!r}')
            return None
        try:
            depth = decode_depth(msg, self.config.depth_unit_mm)
        except ImageDecodeError as err:
            self._reject(getattr(err, 'reason', 'data'), f'rejecting depth image: {err}')
            return None
        except Exception as err:  # noqa: BLE001
            self._reject('data', f'rejecting malformed depth image: {err!r}')
            return None
        intrinsics = self._intrinsics_for(depth)
        if intrinsics is None:
            return None
        try:
            tracker = self.ensure_tracker()
            result = self._sanitise(tracker.track_mm(depth, intrinsics))
        except Exception as err:  # noqa: BLE001 - a tracker bug must not stop the node
            self._reject('tracker_error', f'tracker failed: {err!r}')
            return None
        try:
            result = self._smooth(result, stamp)
            out = FrameOutput(
                stamp=stamp, result=result, depth_mm=depth, intrinsics=intrinsics,
                joints=msgs.joints_pose_array(self.factory, stamp, result),
                fingertips=msgs.fingertip_markers(self.factory, stamp, result),
                skeleton=msgs.skeleton_markers(self.factory, stamp, result))
            if self.config.publish_debug_image:
                overlay = render_overlay(depth, result, intrinsics)
                out.debug_image = msgs.overlay_image_msg(self.factory, stamp, overlay)
        except Exception as err:  # noqa: BLE001
            self._reject('output_error', f'building output messages failed: {err!r}')
            return None
        out.processing_ms = (time.perf_counter() - start) * 1000.0
        latency_ms = (out.processing_ms if now_ns is None
                      else max(0.0, (int(now_ns) - stamp.ns) / 1e6) + out.processing_ms)
        with self._lock:
            self.stats.processed += 1
            self.stats.hands += int(result.hand)
            self._window.processed += 1
            self._window.latency_ms.append(latency_ms)
            self._window.processing_ms.append(out.processing_ms)
        return out

    # -- diagnostics -------------------------------------------------------------------------
    def start_window(self, now_ns: int) -> None:
        """Start the first diagnostics period at ``now_ns`` (else it starts at the first call)."""
        with self._lock:
            self._window.start_ns = int(now_ns)

    def diagnostics(self, now_ns: int, hardware_id: str = '',
                    stamp_ns: int | None = None) -> Any:
        """A ``diagnostic_msgs/DiagnosticArray`` about the period since the previous call.

        Parameters
        ----------
        now_ns : int
            The time (node clock; bag time in replay), nanoseconds: the window's end, and the
            header's stamp unless ``stamp_ns`` is given.
        hardware_id : str
            E.g. the depth image's frame_id.
        stamp_ns : int, optional
            The header's stamp instead of ``now_ns`` (replay: a bag time a ROS time can hold).
        """
        f = self.factory
        period = self._close_period(now_ns)
        status = f.new(
            'diagnostic_msgs/msg/DiagnosticStatus', level=f.byte(_status_level(period)),
            name=self.diagnostic_name, message=_status_message(period), hardware_id=hardware_id,
            values=[f.new('diagnostic_msgs/msg/KeyValue', key=k, value=v)
                    for k, v in _key_values(period).items()])
        stamp = Stamp.from_ns(int(now_ns if stamp_ns is None else stamp_ns))
        return f.new('diagnostic_msgs/msg/DiagnosticArray', header=msgs.header(f, stamp),
                     status=[status])

    def _close_period(self, now_ns: int) -> _Period:
        """End the current diagnostics window at ``now_ns`` (ns), start the next, and sum it up.

        The window and the totals are read under the lock; the figures are computed after.
        """
        with self._lock:
            window, self._window = self._window, _Window(int(now_ns))
            stats = self.stats
            totals = {
                'frames_received': stats.received, 'frames_processed': stats.processed,
                'frames_dropped': stats.dropped, 'frames_rejected': stats.rejected_total,
                'hands_found': stats.hands, 'camera_infos': stats.camera_infos}
            rejected = dict(stats.rejected)
            have_info = self.camera_info is not None
        return _Period(window=window, rate_hz=_rate_hz(window, now_ns),
                       latency_ms=_samples_or_zero(window.latency_ms),
                       processing_ms=_samples_or_zero(window.processing_ms),
                       totals=totals, rejected=rejected, have_info=have_info)

