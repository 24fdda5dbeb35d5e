# Copyright 2026 The ihpe_ros authors. Licensed under the Apache License, Version 2.0.
"""Offline replay: run the tracker node's logic on every depth frame of a rosbag2, without ROS.

:func:`replay_bag` reads the bag with rosbags (:class:`ihpe_ros.bagio.BagSource`), finds the depth
``sensor_msgs/Image`` topic and its ``sensor_msgs/CameraInfo`` topic by type (or uses the given
ones), feeds them in log-time order through :class:`ihpe_ros.ros.node_core.TrackerCore` (every
frame is processed; nothing is dropped) and writes ``/hand/joints``, ``/hand/fingertips``,
``/hand/skeleton``, ``/diagnostics`` (once per second of bag time and at the end) and, with
``gestures=True``, ``/gestures/click`` and ``/gestures/zoom``, at the input frames' log times, into
a new bag (:class:`ihpe_ros.bagio.SafeWriter`: temp folder, renamed when done, also after Ctrl-C).

Bad frames (undecodable, wrong encoding, no camera_info yet, corrupt CDR) are counted per reason
and skipped; other topics and unknown types are ignored; read errors end the input early and are
reported in :attr:`ReplaySummary.problems`.
"""

from __future__ import annotations

import time
from collections import Counter
from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path
from types import MappingProxyType
from typing import TYPE_CHECKING, Any

from ihpe_ros.bagio import BagMessage, BagSource, SafeWriter, check_new_bag, find_topic
from ihpe_ros.errors import BagError, IhpeError

if TYPE_CHECKING:
    from ihpe_ros.ros.node_core import TrackerCore

__all__ = ['OUTPUT_TOPICS', 'ReplaySummary', 'replay_bag']

IMAGE = 'sensor_msgs/msg/Image'
INFO = 'sensor_msgs/msg/CameraInfo'
OUTPUT_TOPICS: Mapping[str, str] = MappingProxyType({
    '/hand/joints': 'geometry_msgs/msg/PoseArray',
    '/hand/fingertips': 'visualization_msgs/msg/MarkerArray',
    '/hand/skeleton': 'visualization_msgs/msg/MarkerArray',
    '/diagnostics': 'diagnostic_msgs/msg/DiagnosticArray',
})
DEBUG_TOPIC = '/hand/debug_image'
#: The status name of the replay's ``/diagnostics``: the live node's, at its default name.
REPLAY_DIAGNOSTIC_NAME = '/hand_tracker: hand tracker'


@dataclass
class ReplaySummary:
    """What a replay did."""

    input_path: str
    output_path: str
    depth_topic: str
    info_topic: str | None
    frames: int = 0
    frames_indexed: int = 0     # depth messages in the bag's index (0: no index)
    processed: int = 0
    hands: int = 0
    rejected: Counter = field(default_factory=Counter)
    clicks: int = 0
    zooms: int = 0
    written: dict = field(default_factory=dict)
    problems: list = field(default_factory=list)
    wall_s: float = 0.0
    setup_s: float = 0.0
    interrupted: bool = False
    overlay_files: int = 0
    video: str | None = None
    gestures: bool = False

    @property
    def rate_hz(self) -> float:
        """Frames per second of the whole call (``wall_s``: setup included)."""
        return self.frames / self.wall_s if self.wall_s > 0 else 0.0

    @property
    def throughput_hz(self) -> float:
        """Frames per second once set up: reading, decoding, tracking, encoding and writing
        every frame, and finalising the output bag (``wall_s - setup_s``). The setup is paid
        once per call: opening the input bag, building the message types, and loading the models
        when no tracker is given."""
        loop_s = self.wall_s - self.setup_s
        return self.frames / loop_s if loop_s > 0 else 0.0

    def text(self) -> str:
        """Human-readable summary (several lines)."""
        rej = ', '.join(f'{k}: {v}' for k, v in sorted(self.rejected.items())) or 'none'
        lines = [
            f'replayed {self.input_path} -> {self.output_path}'
            + (' (interrupted; output finalised)' if self.interrupted else ''),
            f'  depth topic {self.depth_topic}, camera_info topic {self.info_topic}',
            f'  frames: {self.frames}, processed: {self.processed}, hands found: {self.hands}, '
            f'rejected: {sum(self.rejected.values())} ({rej})',
            f'  {self.wall_s:.1f} s, {self.rate_hz:.1f} frames/s ({self.setup_s:.2f} s of setup; '
            f'{self.throughput_hz:.1f} frames/s after it)',
        ]
        if self.gestures or self.clicks or self.zooms:
            lines.append(f'  gestures: {self.clicks} clicks, {self.zooms} zoom messages')
        if self.overlay_files:
            lines.append(f'  overlays: {self.overlay_files} PNGs' +
                         (f', video {self.video}' if self.video else ''))
        lines += [f'  skipped: {p}' for p in self.problems]
        return '\n'.join(lines)


class _Overlays:
    def __init__(self, folder: Path, fps: float = 30.0) -> None:
        try:
            folder.mkdir(parents=True, exist_ok=True)
        except OSError as err:      # (a file of that name, no permission)
            raise IhpeError(f'cannot make the overlay folder {str(folder)!r}: {err}') from err
        self.folder, self.fps = folder, fps
        self.count = 0
        self._video: Any = None
        self.video_path: Path | None = None
        self._video_failed = False

    def add(self, image: Any) -> None:
        import cv2
        cv2.imwrite(str(self.folder / f'frame_{self.count:06d}.png'), image)
        self.count += 1
        if self._video_failed:
            return
        if self._video is None:
            h, w = image.shape[:2]
            for suffix, codec in (('.mp4', 'mp4v'), ('.avi', 'MJPG')):
                path = self.folder / f'overlay{suffix}'
                writer = cv2.VideoWriter(str(path), cv2.VideoWriter_fourcc(*codec), self.fps,
                                         (w, h))
                if writer.isOpened():
                    self._video, self.video_path, self._size = writer, path, (w, h)
                    break
                writer.release()
            else:
                self._video_failed = True
                return
        if (image.shape[1], image.shape[0]) == self._size:
            self._video.write(image)

    def close(self) -> None:
        if self._video is not None:
            self._video.release()


def _progress(total: int, desc: str) -> Any:
    from ihpe_ros.progress import Progress

    return Progress(total, desc)


def _progress_bar(total: int, progress: bool) -> Any:
    """The replay's progress bar over ``total`` depth frames (0: unknown), or a silent one.

    Parameters
    ----------
    total : int
    progress : bool
        False: a :class:`_NoProgress`.

    Returns
    -------
    Progress or _NoProgress
        A context manager with ``update(n)``.
    """
    return _progress(total, 'replay') if progress else _NoProgress()


def _prime_camera_info(source: BagSource, info_topic: str, core: TrackerCore) -> None:
    """Give the core the bag's first usable CameraInfo before any image (counting nothing).

    A camera publishes each image and its CameraInfo with the same stamp, in either order, so a
    recording often starts with an image whose CameraInfo comes just after it. A camera's
    intrinsics do not change within a stream: the first usable one is valid for the frames
    before it. Undecodable and unusable ones are skipped here and counted in the main pass;
    the search stops after :data:`_PRIME_MAX_INFOS` of them (a bag without a usable one is not
    read twice).
    """
    for seen, raw in enumerate(source.messages({info_topic})):
        if seen >= _PRIME_MAX_INFOS:
            return
        try:
            msg = source.deserialize(raw)
        except Exception:  # noqa: BLE001 - counted in the main pass
            continue
        if core.prime_camera_info(msg):
            return


#: CameraInfo messages :func:`_prime_camera_info` looks at, at most (a second of a camera).
_PRIME_MAX_INFOS = 30


#: The latest log time a ``builtin_interfaces/Time`` (int32 seconds) can carry, ns.
_LAST_ROS_TIME_NS = (2**31 - 1) * 1_000_000_000 + 999_999_999


def replay_bag(bag: str | Path, output: str | Path, *, tracker: Any = None,
               gestures: bool = False, depth_topic: str | None = None,
               info_topic: str | None = None, overlay_dir: str | Path | None = None,
               storage: str = 'mcap', progress: bool = True, config: Any = None,
               diagnostics_period_s: float = 1.0, gesture_config: Any = None) -> ReplaySummary:
    """Replay ``bag`` through the tracker and write the outputs to the new bag ``output``.

    Parameters
    ----------
    bag : path
        A rosbag2 folder or ``.mcap``/``.db3`` file.
    output : path
        The output bag folder; must not exist.
    tracker : object with ``track_mm(depth_mm, intrinsics)``, optional
        Default: ``ihpe_ros.tracker.HandTracker()`` (via ``config.model_dir``).
    gestures : bool
        Also run the gesture detector and write ``/gestures/click`` and ``/gestures/zoom``.
    depth_topic, info_topic : str, optional
        Default: found by type (an Image topic with 'depth' in its name preferred).
    overlay_dir : path, optional
        Write one PNG overlay per processed frame there, and ``overlay.mp4`` (or ``.avi``).
    storage : {'mcap', 'sqlite3'}
    progress : bool
        Show a progress bar on stderr.
    config : NodeConfig, optional
    diagnostics_period_s : float
        Bag-time interval between ``/diagnostics`` messages.
    gesture_config : GestureConfig, optional
        The gesture detector's thresholds (default: the gestures node's defaults).

    Returns
    -------
    ReplaySummary
    """
    # Imported before the clock starts: setup_s does not count module imports.
    from ihpe_ros.ros.gestures import GestureDetector
    from ihpe_ros.ros.messages import RosbagsFactory
    from ihpe_ros.ros.node_core import TrackerCore

    bag, output = Path(bag), Path(output)
    # Before any work: the models are not loaded nor the overlay folder made for nothing.
    check_new_bag(output, storage)
    if overlay_dir is not None and Path(overlay_dir).exists() and not Path(overlay_dir).is_dir():
        raise IhpeError(f'--overlay {str(overlay_dir)!r} exists and is not a folder')
    if not diagnostics_period_s > 0:
        raise ValueError(f'diagnostics_period_s must be positive, got {diagnostics_period_s!r}')
    start = time.perf_counter()
    with BagSource(bag) as source:
        depth, info = _pick_topics(source, depth_topic, info_topic)
        summary = _new_summary(bag, output, depth, info, depth_topic, gestures, info_topic)
        factory = RosbagsFactory()
        # (The live node's status name, which diagnostic aggregators are set up for.)
        core = TrackerCore(factory, tracker=tracker, config=config,
                           diagnostic_name=REPLAY_DIAGNOSTIC_NAME)
        core.ensure_tracker()
        if info is not None:
            _prime_camera_info(source, info, core)
        detector = GestureDetector(gesture_config) if gestures else None
        overlays = _Overlays(Path(overlay_dir)) if overlay_dir is not None else None
        total = source.message_count(depth)
        writer = SafeWriter(output, storage=storage, typestore=factory.typestore)
        main_pass = _MainPass(source, depth, info, core, writer, factory, detector, overlays,
                              summary, diagnostics_period_s)
        try:
            with writer, _progress_bar(total, progress) as bar:
                _add_output_topics(writer, core.config.publish_debug_image, gestures)
                # The setup: opening the bag, the models, the output bag and its serialisers.
                summary.setup_s = time.perf_counter() - start
                try:
                    main_pass.run(bar)
                except KeyboardInterrupt:
                    summary.interrupted = True
                main_pass.finish()
        finally:
            _close_overlays(overlays, summary)
        summary.problems += source.problems
        summary.frames_indexed = total
        if total and summary.frames < total and not summary.interrupted:
            # (Records the reader skipped without an error, e.g. zeroed or mislabelled ones.)
            summary.problems.append(f'{bag}: its index lists {total} messages on {depth}; '
                                    f'{summary.frames} of them could be read')
    return _finish_summary(summary, core, writer, start)


def _pick_topics(source: BagSource, depth_topic: str | None,
                 info_topic: str | None) -> tuple[str, str | None]:
    """The depth Image topic and its CameraInfo topic, given or found by type.

    The depth type's deserialiser is generated now, so that its cost falls in the setup.

    Parameters
    ----------
    source : BagSource
        The open input bag.
    depth_topic, info_topic : str or None
        The topics the user named (checked), or None to find them by type.

    Returns
    -------
    depth : str
    info : str or None
        None when the bag has no CameraInfo topic.

    Raises
    ------
    BagError
        No Image topic in the bag, or a named topic missing or of another type.
    """
    depth = find_topic(source.topics, IMAGE, depth_topic, prefer=('depth', 'rect'))
    if depth is None:
        raise BagError(f'no sensor_msgs/msg/Image topic in {str(source.path)!r}; topics: '
                       f'{source.topics}')
    source.prepare(source.topics[depth])
    info = find_topic(source.topics, INFO, info_topic, prefer=_namespaces(depth))
    return depth, info


def _new_summary(bag: Path, output: Path, depth: str, info: str | None,
                 depth_topic: str | None, gestures: bool,
                 info_topic: str | None = None) -> ReplaySummary:
    """The summary before the replay, with a note when a topic was guessed badly.

    Parameters
    ----------
    bag, output : Path
        The input and output bags.
    depth, info : str, str or None
        The topics replayed (:func:`_pick_topics`).
    depth_topic : str or None
        The depth topic the user named; None: ``depth`` was found by type.
    gestures : bool
        Whether the gesture detector runs.
    info_topic : str or None
        The CameraInfo topic the user named; None: ``info`` was found by type.

    Returns
    -------
    ReplaySummary
    """
    summary = ReplaySummary(str(bag), str(output), depth, info, gestures=gestures)
    if depth_topic is None and 'depth' not in depth.lower():
        summary.problems.append(f'no Image topic with "depth" in its name; replaying '
                                f'{depth} (choose another with --depth-topic)')
    beside = depth.rsplit('/', 1)[0] + '/'          # the depth topic's namespace ('/' at root)
    if info is not None and info_topic is None and not info.startswith(beside):
        summary.problems.append(f'no CameraInfo topic in {beside}; using {info}, which may '
                                'belong to another camera (choose another with --info-topic)')
    return summary


@dataclass
class _MainPass:
    """The main pass over the input bag: its messages through the core, the outputs to the bag.

    Where the pass is in bag time is kept here, not in the loop, so that a pass ended by Ctrl-C
    can still be finalised (:meth:`finish`).

    Attributes
    ----------
    source : BagSource
        The open input bag.
    depth, info : str, str or None
        The depth Image topic and its CameraInfo topic (None: none).
    core : TrackerCore
    writer : SafeWriter
        The open output bag, its topics added.
    factory : RosbagsFactory
        Builds the gesture messages.
    detector : GestureDetector or None
        None: gestures off.
    overlays : _Overlays or None
        None: no overlays.
    summary : ReplaySummary
        Counts frames, clicks and zooms, and notes clamped ``/diagnostics`` stamps.
    diagnostics_period_s : float
        Bag-time interval between ``/diagnostics`` messages, s.
    last_ns : int
        Log time of the latest message read, ns (0 before the first).
    last_diagnostics_ns : int or None
        Log time of the latest ``/diagnostics`` message, ns: at first that of the first message
        read (the first period starts there); None before it.
    frame_id : str
        The latest processed frame's ``frame_id`` (the diagnostics' ``hardware_id``).
    frames_since_diagnostics : int
        Depth frames handled since the last ``/diagnostics`` written.
    """

    source: BagSource
    depth: str
    info: str | None
    core: TrackerCore
    writer: SafeWriter
    factory: Any
    detector: Any
    overlays: _Overlays | None
    summary: ReplaySummary
    diagnostics_period_s: float
    last_ns: int = field(default=0, init=False)
    last_diagnostics_ns: int | None = field(default=None, init=False)
    frame_id: str = field(default='', init=False)
    frames_since_diagnostics: int = field(default=0, init=False)

    def run(self, bar: Any) -> None:
        """Feed every depth and CameraInfo message to the core, in log-time order.

        A read error ends the input early (noted in ``source.problems``); a ``KeyboardInterrupt``
        is left to the caller, with the state so far kept for :meth:`finish`.

        Parameters
        ----------
        bar : Progress or _NoProgress
            Advanced by one per depth frame.
        """
        wanted = {self.depth} | ({self.info} if self.info else set())
        for raw in self.source.messages(wanted):
            self._message(raw, bar)

    def _message(self, raw: BagMessage, bar: Any) -> None:
        """One raw message: a CameraInfo to the core, a depth frame through it; an undecodable
        one counted (a depth frame also as a frame).

        Parameters
        ----------
        raw : BagMessage
            Of the depth or the CameraInfo topic; ``raw.timestamp`` is its log time, ns.
        bar : Progress or _NoProgress
        """
        self.last_ns = raw.timestamp
        if self.last_diagnostics_ns is None:
            self.last_diagnostics_ns = raw.timestamp
            self.core.start_window(raw.timestamp)
        try:
            msg = self.source.deserialize(raw)
        except Exception as err:  # noqa: BLE001 - corrupt CDR: count, go on
            self.core.reject_undecodable('image' if raw.topic == self.depth else 'camera_info',
                                         err)
            if raw.topic == self.depth:
                self.summary.frames += 1
                bar.update(1)
            return
        if raw.topic == self.info:
            self.core.on_camera_info(msg)
            return
        self._frame(raw.timestamp, msg, bar)

    def _frame(self, log_time_ns: int, msg: Any, bar: Any) -> None:
        """Track one depth frame and write its outputs, then ``/diagnostics`` when a period is
        over.

        Parameters
        ----------
        log_time_ns : int
            The frame's log time, ns: the outputs' log time.
        msg : sensor_msgs/Image
        bar : Progress or _NoProgress
        """
        from ihpe_ros.overlay import render_overlay

        self.summary.frames += 1
        self.frames_since_diagnostics += 1
        out = self.core.process(msg)
        if out is not None:
            self.frame_id = out.stamp.frame_id
            _write_outputs(self.writer, log_time_ns, out, self.factory, self.detector,
                           self.summary)
            if self.overlays is not None:
                self.overlays.add(render_overlay(out.depth_mm, out.result, out.intrinsics))
        if log_time_ns - self.last_diagnostics_ns >= self.diagnostics_period_s * 1e9:
            self._write_diagnostics(log_time_ns)
            self.last_diagnostics_ns = log_time_ns
        # Last: a Ctrl-C raised in the bar's update comes after the frame is done and counted
        # alike in the summary and in the core (and so in /diagnostics).
        bar.update(1)

    def finish(self) -> None:
        """Write the last ``/diagnostics`` (at the latest message's log time) if a depth frame
        came since the last one written (else it would report an empty period, as after a
        CameraInfo logged just after the last image); also after Ctrl-C."""
        if self.frames_since_diagnostics:
            self._write_diagnostics(self.last_ns)

    def _write_diagnostics(self, log_time_ns: int) -> None:
        """The core's ``/diagnostics`` about the period that ends at ``log_time_ns`` (ns), written
        at that log time."""
        self.writer.write('/diagnostics', log_time_ns, self.core.diagnostics(
            log_time_ns, self.frame_id, _ros_time(log_time_ns, self.summary)))
        self.frames_since_diagnostics = 0


def _close_overlays(overlays: _Overlays | None, summary: ReplaySummary) -> None:
    """Close the overlay video (None: no overlays) and count the files in ``summary``."""
    if overlays is not None:
        overlays.close()
        summary.overlay_files = overlays.count
        summary.video = str(overlays.video_path) if overlays.video_path else None


def _finish_summary(summary: ReplaySummary, core: TrackerCore, writer: SafeWriter,
                    start: float) -> ReplaySummary:
    """``summary`` completed: the core's counts, the messages written, the wall time.

    Parameters
    ----------
    summary : ReplaySummary
    core : TrackerCore
    writer : SafeWriter
        The closed output bag.
    start : float
        :func:`time.perf_counter` at the start of the call, s.

    Returns
    -------
    ReplaySummary
        ``summary`` itself.
    """
    _add_counts(summary, core)
    summary.written = dict(writer.counts)
    summary.wall_s = time.perf_counter() - start
    return summary


def _add_output_topics(writer: SafeWriter, debug_image: bool, gestures: bool) -> None:
    """The output bag's topics: :data:`OUTPUT_TOPICS`, and the debug image and gesture ones
    when they are on."""
    from ihpe_ros.ros.gestures import GESTURE_TOPICS

    for topic, msgtype in OUTPUT_TOPICS.items():
        writer.add_topic(topic, msgtype)
    if debug_image:
        writer.add_topic(DEBUG_TOPIC, IMAGE)
    if gestures:
        for topic, msgtype in GESTURE_TOPICS.items():
            writer.add_topic('/' + topic, msgtype)


def _write_outputs(writer: SafeWriter, log_time_ns: int, out: Any, factory: Any,
                   detector: Any, summary: ReplaySummary) -> None:
    """One processed frame's messages (a ``FrameOutput``) at the input's log time, and the
    gesture events the detector (None: gestures off) finds in them, counted in ``summary``."""
    from ihpe_ros.ros.gestures import decode_fingertips, event_message

    writer.write('/hand/joints', log_time_ns, out.joints)
    writer.write('/hand/fingertips', log_time_ns, out.fingertips)
    writer.write('/hand/skeleton', log_time_ns, out.skeleton)
    if out.debug_image is not None:
        writer.write(DEBUG_TOPIC, log_time_ns, out.debug_image)
    if detector is None:
        return
    for event in detector.update(decode_fingertips(out.fingertips)):
        topic, event_msg = event_message(factory, event)
        writer.write('/' + topic, log_time_ns, event_msg)
        summary.clicks += topic.endswith('click')
        summary.zooms += topic.endswith('zoom')


def _add_counts(summary: ReplaySummary, core: TrackerCore) -> None:
    """The core's counts into the summary: frames processed, hands, rejected frames by reason
    (unusable CameraInfos as a problem line: they are not frames)."""
    summary.processed = core.stats.processed
    summary.hands = core.stats.hands
    for reason, count in core.stats.rejected.items():
        if reason != 'camera_info':
            summary.rejected[reason] += count
        elif count:
            summary.problems.append(f'{count} unusable or undecodable CameraInfo messages '
                                    f'ignored')


def _ros_time(log_time_ns: int, summary: ReplaySummary) -> int:
    """A bag log time as the stamp of a ``/diagnostics`` header: itself when a ROS time can
    hold it, else (after January 2038, or negative) clamped to the range, noted once."""
    if 0 <= log_time_ns <= _LAST_ROS_TIME_NS:
        return log_time_ns
    note = ('bag log times outside what a ROS time holds (int32 seconds); the /diagnostics '
            'stamps are clamped to that range (the messages keep the bag log times)')
    if note not in summary.problems:
        summary.problems.append(note)
    return min(max(log_time_ns, 0), _LAST_ROS_TIME_NS)


def _namespaces(topic: str) -> tuple[str, ...]:
    """Prefixes of ``topic``'s namespace, longest first (``/a/b/c`` -> ``/a/b/``, ``/a/``).

    A CameraInfo topic sharing more of them with the depth topic wins (its camera_info sibling).
    """
    parts = topic.split('/')[:-1]
    return tuple('/'.join(parts[:n]) + '/' for n in range(len(parts), 1, -1)) + ('depth',)


class _NoProgress:
    def __enter__(self) -> _NoProgress:
        return self

    def __exit__(self, *exc: object) -> None:
        pass

    def update(self, n: int = 1) -> None:
        pass
