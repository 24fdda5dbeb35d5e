# Copyright 2026 The ihpe_ros authors. Licensed under the Apache License, Version 2.0.
"""The whole IHPE tracker: segmentation -> cascade -> stretched-finger detection -> voting.

:class:`HandTracker` is the one object the ROS node, the bag replay and the command-line tools
call. It imports no ROS. One call maps a depth image and its intrinsics to a
:class:`~ihpe_ros.result.TrackResult`; a frame without a usable hand gives a normal result with
``hand=False`` and a reason, never an exception.
"""

from __future__ import annotations

import inspect
import math
import numbers
import time
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from ihpe_ros.camera import Intrinsics
from ihpe_ros.cascade import MAX_STARTS, CascadedHandRegressor
from ihpe_ros.finger_namer import MODEL_NAME as NAMER_NAME
from ihpe_ros.finger_namer import FingerNamer
from ihpe_ros.finger_verifier import MODEL_NAME as VERIFIER_NAME
from ihpe_ros.finger_verifier import FingerVerifier
from ihpe_ros.fingers import FingerParams, assign_fingers, detect_stretched_fingers
from ihpe_ros.joints import FINGER_JOINTS, NUM_FINGERS, NUM_JOINTS
from ihpe_ros.model_io import model_paths
from ihpe_ros.result import TrackResult
from ihpe_ros.segmentation import SegmentationParams, segment_hand
from ihpe_ros.voting import VotingForest, VotingParams, shift_along_fingers, vote_joints

__all__ = ['HandTracker', 'TrackerConfig', 'clamp_to_frustum', 'decimate', 'decimation_factor',
           'depth_to_mm']


@dataclass(frozen=True)
class TrackerConfig:
    """Settings of every stage of the tracker.

    Attributes
    ----------
    segmentation : SegmentationParams
    fingers : FingerParams
        Thresholds of the stretched-finger detector (the paper's decision).
    verify_fingers : bool
        With a finger verifier loaded (``finger_verifier.*`` in the model folder), detect with
        its loose candidate settings and keep the candidates that pass ``fingers``' thresholds
        or that the verifier accepts (:mod:`ihpe_ros.finger_verifier`); False uses the
        thresholds alone.
    learned_naming : bool
        With a finger namer loaded (``finger_namer.*`` in the model folder), name the detected
        fingers by its learned probabilities (:mod:`ihpe_ros.finger_namer`); False (or no
        namer) names them by the paper's Eq. 3.
    voting : VotingParams
    refine : bool
        Run the stretched-finger refinement (False gives the paper's baseline).
    near_mm, far_mm : float
        Depth range joints are kept in (the frustum's near and far planes), mm.
    cascade_starts : int
        Initial palms the baseline cascade starts from, 1 (the paper's cascade) to
        :data:`~ihpe_ros.cascade.MAX_STARTS` (9). More starts, fused by the median, give a more
        accurate baseline at about 0.35 ms per extra start at 320x240
        (:meth:`~ihpe_ros.cascade.CascadedHandRegressor.predict`; figures in the README).
    max_width : int
        Wider images are processed decimated by the smallest integer factor that brings them to
        at most this width (640x480 -> 320x240): features are metric, so the models do not care,
        and a hand at arm's length still spans tens of pixels. 0 disables decimation.
    min_focal_px : float
        ... but by a smaller factor where the decimated focal length (the mean of fx and fy)
        would fall below this, pixels (:func:`decimation_factor`). The training cameras have
        190-310 px once decimated; 848x480 (f = 421 px) becomes 283x160 at 140 px, while
        424x240 (f = 211 px) stays undecimated instead of going to 212x120 at 105 px, which
        tracked worse (README, "Camera resolution").
    """

    segmentation: SegmentationParams = field(default_factory=SegmentationParams)
    fingers: FingerParams = field(default_factory=FingerParams)
    verify_fingers: bool = True
    learned_naming: bool = True
    voting: VotingParams = field(default_factory=VotingParams)
    refine: bool = True
    near_mm: float = 50.0
    far_mm: float = 5000.0
    cascade_starts: int = 1
    max_width: int = 400
    min_focal_px: float = 120.0

    def decimation_for(self, intrinsics: Intrinsics) -> int:
        """The factor the tracker decimates an image of this camera by (1: not at all)."""
        return decimation_factor(intrinsics.width, self.max_width,
                                 0.5 * (float(intrinsics.fx) + float(intrinsics.fy)),
                                 self.min_focal_px)

    def __post_init__(self) -> None:
        starts = self.cascade_starts
        if (not isinstance(starts, numbers.Integral) or isinstance(starts, bool)
                or not 1 <= starts <= MAX_STARTS):
            raise ValueError(f'cascade_starts must be an integer from 1 to {MAX_STARTS}, got '
                             f'{starts!r}')


def _takes_n_starts(cascade) -> bool:
    """Whether ``cascade.predict`` accepts ``n_starts`` (a cascade given to HandTracker may be
    another object with a ``predict``)."""
    try:
        parameters = inspect.signature(cascade.predict).parameters
    except (TypeError, ValueError):
        return True         # not introspectable: let the first frame tell
    return 'n_starts' in parameters or any(
        p.kind is inspect.Parameter.VAR_KEYWORD for p in parameters.values())


def depth_to_mm(depth: np.ndarray) -> np.ndarray:
    """Convert a REP 118 depth image to float32 millimetres.

    Parameters
    ----------
    depth : ndarray of shape (H, W)
        uint16 in millimetres, or float32/float64 in metres; 0, NaN and inf are invalid.

    Returns
    -------
    ndarray of shape (H, W), float32
        Depth in mm, 0 where invalid (NaN, inf, negative).
    """
    depth = np.asarray(depth)
    if depth.ndim != 2:
        raise ValueError(f'expected a (H, W) depth image, got shape {depth.shape}')
    if depth.dtype == np.uint16:
        return depth.astype(np.float32)
    if depth.dtype.kind == 'f':
        with np.errstate(invalid='ignore', over='ignore'):
            mm = depth.astype(np.float32) * np.float32(1000.0)
        mm[~np.isfinite(mm) | (mm < 0)] = 0.0
        return mm
    raise ValueError(f'expected uint16 (mm) or float (m) depth, got dtype {depth.dtype}')


def decimation_factor(width: int, max_width: int, focal_px: float = math.inf,
                      min_focal_px: float = 0.0) -> int:
    """Smallest integer factor that brings ``width`` to at most ``max_width`` (1 if off), lowered
    while it would take the focal length ``focal_px`` (pixels) below ``min_focal_px``."""
    if max_width <= 0 or width <= max_width:
        return 1
    factor = -(-int(width) // int(max_width))
    while factor > 1 and focal_px / factor < min_focal_px:
        factor -= 1
    return factor


def decimate(depth_mm: np.ndarray, intrinsics: Intrinsics,
             factor: int) -> tuple[np.ndarray, Intrinsics]:
    """Keep every ``factor``-th pixel of each row and column, and the matching intrinsics.

    Pixel ``(u, v)`` of the result is pixel ``(factor u, factor v)`` of the input, so
    ``f' = f / factor`` and ``c' = c / factor`` (not the area-resize convention of
    :meth:`Intrinsics.scaled`). Nearest-pixel sampling keeps depth values real (no mixing of hand
    and background at edges).

    Parameters
    ----------
    depth_mm : ndarray of shape (H, W)
    intrinsics : Intrinsics
    factor : int, >= 1

    Returns
    -------
    (ndarray of shape (ceil(H / factor), ceil(W / factor)), Intrinsics)
    """
    small = depth_mm[::factor, ::factor]
    return small, Intrinsics(intrinsics.fx / factor, intrinsics.fy / factor,
                             intrinsics.cx / factor, intrinsics.cy / factor,
                             small.shape[1], small.shape[0])


def clamp_to_frustum(joints_mm: np.ndarray, intrinsics: Intrinsics, near_mm: float,
                     far_mm: float) -> np.ndarray:
    """Move joints into the camera frustum: depth in [near, far], pixel inside the image.

    A joint at ``z <= 0`` (a gross estimate) is projected as if it were on the near plane.

    Parameters
    ----------
    joints_mm : ndarray of shape (J, 3), mm, finite
    intrinsics : Intrinsics
    near_mm, far_mm : float

    Returns
    -------
    ndarray of shape (J, 3), float32
    """
    # Intrinsics.project / unproject's arithmetic, with the near plane for z <= 0.
    p = np.asarray(joints_mm, dtype=np.float64)
    z = p[:, 2]
    z_proj = np.where(z > 0, z, float(near_mm))
    fx, fy, cx, cy = intrinsics.fx, intrinsics.fy, intrinsics.cx, intrinsics.cy
    u = np.clip(fx * p[:, 0] / z_proj + cx, -0.5, intrinsics.width - 0.5)
    v = np.clip(fy * p[:, 1] / z_proj + cy, -0.5, intrinsics.height - 0.5)
    z = np.clip(z, near_mm, far_mm)
    out = np.empty(p.shape, dtype=np.float32)
    out[:, 0] = (u - cx) * z / fx
    out[:, 1] = (v - cy) * z / fy
    out[:, 2] = z
    return out


def _joint_confidence(joints_mm: np.ndarray, mask: np.ndarray, intrinsics: Intrinsics,
                      refined: np.ndarray, spread_mm: np.ndarray) -> np.ndarray:
    """Heuristic per-joint confidence in [0, 1].

    A joint the cascade placed over the hand mask scores 0.5 (0.25 off the mask); a joint that
    won votes scores 0.6 to 1 depending on how tightly its votes agree.
    """
    uvz = intrinsics.project(joints_mm)
    h, w = mask.shape
    u = np.clip(np.round(uvz[:, 0]).astype(int), 0, w - 1)
    v = np.clip(np.round(uvz[:, 1]).astype(int), 0, h - 1)
    on_mask = mask[v, u]
    confidence = np.where(on_mask, 0.5, 0.25).astype(np.float32)
    voted = 0.6 + 0.4 * np.exp(-spread_mm / 10.0)
    return np.where(refined, voted, confidence).astype(np.float32)


def _baseline_answer(baseline: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray,
                                                       np.ndarray]:
    """The baseline as the answer: nothing refined, no votes, no finger stretched.

    Parameters
    ----------
    baseline : ndarray of shape (21, 3), float32, mm
        The cascade's joints, camera optical frame.

    Returns
    -------
    (joints, refined, spread, stretched)
        ``joints`` (21, 3) float32 mm: a copy of ``baseline``; ``refined`` (21,) bool and
        ``spread`` (21,) float32 mm: zeros; ``stretched`` (5,) bool: False.
    """
    return (baseline.copy(), np.zeros(NUM_JOINTS, bool), np.zeros(NUM_JOINTS, np.float32),
            np.zeros(NUM_FINGERS, bool))


def _place_named_fingers(assigned: dict, joints: np.ndarray, stretched: np.ndarray) -> list[int]:
    """Put each named finger's detected joints into ``joints`` and mark it stretched, in place,
    where all its detected joints are finite.

    Parameters
    ----------
    assigned : dict
        Finger index -> detection (``joints_mm`` (4, 3) float32 mm, root (MCP) to tip).
    joints : ndarray of shape (21, 3), float32, mm
        Written in place: a finger's three joints after its root, when all three detected ones
        are finite.
    stretched : ndarray of shape (5,), bool
        Set in place for every named finger whose detected joints are finite.

    Returns
    -------
    list of int
        The joint indices written, finger by finger, root to tip (the joints to vote on).
    """
    update = []
    for finger, detection in assigned.items():
        chain = FINGER_JOINTS[finger, 1:]
        candidate = np.asarray(detection.joints_mm[1:], dtype=np.float32)
        if np.all(np.isfinite(candidate)):
            stretched[finger] = True
            joints[chain] = candidate
            update.extend(int(j) for j in chain)
    return update


def _keep_finite_votes(voted: np.ndarray, placed: np.ndarray, refined: np.ndarray,
                       spread: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The voted joints where they are finite, the placed (pre-vote) ones elsewhere.

    Parameters
    ----------
    voted : ndarray of shape (21, 3), float32, mm
        The joints after voting (and the axial shift).
    placed : ndarray of shape (21, 3), float32, mm
        The joints before voting: the baseline with the named fingers' detected joints; finite.
    refined : ndarray of shape (21,), bool
    spread : ndarray of shape (21,), float32, mm
        The votes' result per joint.

    Returns
    -------
    (joints, refined, spread)
        A joint whose vote is not finite takes its placed position, is not refined and has no
        spread.
    """
    bad = ~np.isfinite(voted).all(axis=1)
    if not bad.any():
        return voted, refined, spread
    joints, refined, spread = voted.copy(), refined.copy(), spread.copy()
    joints[bad], refined[bad], spread[bad] = placed[bad], False, 0.0
    return joints, refined, spread


def _mask_at_input_size(mask: np.ndarray, factor: int, shape: tuple[int, ...]) -> np.ndarray:
    """The hand mask of the processed image at the size of the image given to the tracker.

    Parameters
    ----------
    mask : ndarray of shape (h, w), bool
        Hand mask of the processed image (decimated by ``factor``).
    factor : int
        The decimation applied (1: none; ``mask`` is returned as it is).
    shape : tuple of int
        ``(H, W)`` of the input image.

    Returns
    -------
    ndarray of shape (H, W), bool
        Each mask pixel repeated over the ``factor x factor`` pixels it was sampled from.
    """
    if factor > 1:
        mask = np.repeat(np.repeat(mask, factor, axis=0), factor, axis=1)
        mask = np.pad(mask, ((0, max(0, shape[0] - mask.shape[0])),
                             (0, max(0, shape[1] - mask.shape[1]))))
        mask = mask[:shape[0], :shape[1]]
    return mask


def _has_model(model_dir: str | Path | None, name: str) -> bool:
    """Whether ``model_dir`` holds ``name.json`` or ``name.npz``."""
    return model_dir is not None and any(p.exists() for p in model_paths(model_dir, name))


def _require_msra_cascade(cascade: object, model_dir: str | Path | None) -> None:
    """ModelFileError unless the cascade gives MSRA's 21 joints (the refinement, the nodes and
    the other models work on them); a cascade of another layout (trained on ICVL) would find
    "no finite estimate" on every frame."""
    layout = getattr(getattr(cascade, 'layout_', None), 'name', 'msra')
    if layout != 'msra':
        from ihpe_ros.errors import ModelFileError
        where = f' in {str(model_dir)!r}' if model_dir is not None else ''
        raise ModelFileError(f'the cascade{where} gives {layout!r} joints; the tracker needs a '
                             "cascade trained on MSRA-layout joints ('msra')")


class HandTracker:
    """IHPE hand tracker: cascaded regression refined on the stretched-out fingers.

    Parameters
    ----------
    model_dir : str or Path, optional
        Folder with ``cascade.npz/json`` and ``voting.npz/json`` (and, optionally,
        ``finger_verifier.npz/json`` and ``finger_namer.npz/json``); the shipped ``models/`` by
        default. Loading validates every file (no pickle) and raises
        :class:`~ihpe_ros.errors.ModelFileError` naming the file when one is missing or corrupt.
    config : TrackerConfig, optional
    cascade : CascadedHandRegressor, optional
        An already loaded baseline (instead of reading it from ``model_dir``).
    voting : VotingForest, optional
        An already loaded voting forest.
    verifier : FingerVerifier, optional
        An already loaded finger verifier; by default read from ``model_dir`` when it holds
        one, else the detector's thresholds decide alone (so a tracker built from a ``cascade``
        and ``voting`` without ``model_dir`` has no verifier unless one is given here).
    namer : FingerNamer, optional
        An already loaded finger namer; read from ``model_dir`` like the verifier, else the
        detected fingers are named by Eq. 3.
    """

    def __init__(self, model_dir: str | Path | None = None, config: TrackerConfig | None = None,
                 cascade: CascadedHandRegressor | None = None,
                 voting: VotingForest | None = None,
                 verifier: FingerVerifier | None = None,
                 namer: FingerNamer | None = None) -> None:
        if model_dir is None and (cascade is None or voting is None):
            from ihpe_ros.resources import models_dir
            model_dir = models_dir()
        elif model_dir is not None and not Path(model_dir).is_dir():
            from ihpe_ros.errors import ModelFileError
            raise ModelFileError(f'model folder {str(model_dir)!r} does not exist or is not a '
                                 f'folder (leave the option out to use the shipped models)')
        self.config = config or TrackerConfig()
        t0 = time.perf_counter()
        self.cascade = cascade if cascade is not None else CascadedHandRegressor.load(model_dir)
        _require_msra_cascade(self.cascade, model_dir)
        self.voting = voting if voting is not None else VotingForest.load(model_dir)
        # Optional models: loaded when either of their two files is there (a missing half is
        # the loader's clear error, not a model silently left out).
        if verifier is None and _has_model(model_dir, VERIFIER_NAME):
            verifier = FingerVerifier.load(model_dir)
        self.verifier = verifier
        if namer is None and _has_model(model_dir, NAMER_NAME):
            namer = FingerNamer.load(model_dir)
        self.namer = namer
        if self.config.cascade_starts != 1 and not _takes_n_starts(self.cascade):
            raise ValueError(f'cascade_starts={self.config.cascade_starts} needs a cascade whose '
                             'predict takes n_starts (CascadedHandRegressor does)')
        self.model_load_s = time.perf_counter() - t0
        self.model_dir = Path(model_dir) if model_dir is not None else None

    def track(self, depth: np.ndarray, intrinsics: Intrinsics) -> TrackResult:
        """Track the hand in a REP 118 depth image (uint16 mm or float32 m).

        Never raises for bad image content: an unusable frame gives ``hand=False`` with a reason.
        """
        try:
            depth_mm = depth_to_mm(depth)
        except ValueError as err:
            return TrackResult.no_hand(f'bad depth image: {err}')
        return self.track_mm(depth_mm, intrinsics)

    def finger_candidates(self, depth_mm: np.ndarray, intrinsics: Intrinsics,
                          params: FingerParams) -> tuple[list, np.ndarray] | None:
        """The steps of :meth:`track_mm` up to finger detection, for training a verifier.

        Decimation, segmentation and the baseline exactly as in :meth:`track_mm` (the same
        code), then the detector with ``params`` (no verifier, no naming).

        Parameters
        ----------
        depth_mm : ndarray of shape (H, W)
            Depth, mm.
        intrinsics : Intrinsics
        params : FingerParams

        Returns
        -------
        (list of DetectedFinger, ndarray of shape (21, 3)) or None
            The candidates (camera frame, so they compare with labels at full resolution) and
            the baseline joints, mm; None without a hand.
        """
        prepared, _ = self._segment_and_baseline(depth_mm, intrinsics, {})
        if prepared is None:
            return None
        depth, intr, segment, baseline, _ = prepared
        detected = detect_stretched_fingers(segment.mask, depth, intr, params,
                                            segment.palm_center_uv)
        return detected, baseline

    def detected_fingers(self, depth_mm: np.ndarray, intrinsics: Intrinsics
                         ) -> tuple[list, np.ndarray] | None:
        """The steps of :meth:`track_mm` up to the naming of the fingers, for training a namer.

        Returns
        -------
        (list of DetectedFinger, ndarray of shape (21, 3)) or None
            The stretched fingers as :meth:`track_mm` detects them (verifier included) before
            it names them, and the baseline joints, mm; None without a hand.
        """
        prepared, _ = self._segment_and_baseline(depth_mm, intrinsics, {})
        if prepared is None:
            return None
        depth, intr, segment, baseline, _ = prepared
        return self._stretched_fingers(depth, intr, segment, baseline), baseline

    def _stretched_fingers(self, depth_mm: np.ndarray, intrinsics: Intrinsics, segment,
                           baseline: np.ndarray) -> list:
        """The detector (with the verifier when loaded and enabled) on a segmented frame."""
        config = self.config
        verify = self.verifier is not None and config.verify_fingers
        params = self.verifier.candidate_params if verify else config.fingers
        # (Without the forearm direction: dropping tips towards the forearm measured no better
        # with the verifier, 18.19 against 18.14 mm on the live-like set; docs/experiments.md.)
        detected = detect_stretched_fingers(segment.mask, depth_mm, intrinsics, params,
                                            segment.palm_center_uv)
        if verify:
            detected = self.verifier.keep(detected, baseline, config.fingers)
        return detected

    def _name_fingers(self, detected: list, baseline: np.ndarray) -> dict:
        """Finger index -> detection: the learned namer when loaded and enabled, else Eq. 3."""
        if not detected:
            return {}
        if self.namer is not None and self.config.learned_naming:
            return self.namer.assign(detected, baseline)
        return assign_fingers(detected, baseline)

    def _segment_and_baseline(self, depth_mm: np.ndarray, intrinsics: Intrinsics,
                              timings: dict[str, float]) -> tuple[tuple | None, str]:
        """Validate, decimate and clean the image, segment the hand and run the cascade.

        Returns ``((depth_mm, intrinsics, segment, baseline, factor), '')`` in the processed
        image's resolution (float32 mm, 0 invalid; clamped (21, 3) mm; ``factor`` the
        decimation applied), or ``(None, reason)``. Fills
        ``timings`` with 'segmentation' and 'cascade' (ms).
        """
        config = self.config
        t0 = time.perf_counter()
        depth_mm = np.asarray(depth_mm)
        if depth_mm.ndim != 2 or depth_mm.size == 0:
            return None, f'bad depth image shape {depth_mm.shape}'
        if depth_mm.dtype.kind not in 'uif':
            # (bool, complex, object, strings: no depth; complex would lose its imaginary part.)
            return None, f'depth of dtype {depth_mm.dtype} is not a number of mm'
        if depth_mm.shape != (intrinsics.height, intrinsics.width):
            return None, (f'image is {depth_mm.shape[1]}x{depth_mm.shape[0]} but the camera '
                          f'info says {intrinsics.width}x{intrinsics.height}')
        problem = intrinsics.principal_point_problem()
        if problem:
            return None, problem
        factor = config.decimation_for(intrinsics)
        if factor > 1:
            depth_mm, intrinsics = decimate(depth_mm, intrinsics, factor)
        if np.issubdtype(depth_mm.dtype, np.unsignedinteger):
            # 16UC1 from a camera: no NaN, inf or negative value to clear.
            depth_mm = depth_mm.astype(np.float32)
        else:
            depth_mm = depth_mm.astype(np.float32, copy=True)
            depth_mm[~np.isfinite(depth_mm) | (depth_mm < 0)] = 0.0

        segment = segment_hand(depth_mm, intrinsics, config.segmentation)
        t1 = time.perf_counter()
        timings['segmentation'] = (t1 - t0) * 1e3
        if not segment.found:
            return None, segment.reason

        # (n_starts only when asked for: a cascade given to the constructor may not take it.)
        starts = {} if config.cascade_starts == 1 else {'n_starts': config.cascade_starts}
        baseline = self.cascade.predict(depth_mm, intrinsics, segment=segment, **starts)
        timings['cascade'] = (time.perf_counter() - t1) * 1e3
        if baseline.shape != (NUM_JOINTS, 3) or not np.all(np.isfinite(baseline)):
            return None, 'the cascade gave no finite estimate'
        baseline = clamp_to_frustum(baseline, intrinsics, config.near_mm, config.far_mm)
        return (depth_mm, intrinsics, segment, baseline, factor), ''

    def _voted_joints(self, depth_mm: np.ndarray, mask: np.ndarray, intrinsics: Intrinsics,
                      joints: np.ndarray, update: list[int]
                      ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Vote the joints ``update`` and shift the voted ones along their fingers.

        Parameters
        ----------
        depth_mm : ndarray of shape (H, W), float32, mm
            The processed image.
        mask : ndarray of shape (H, W), bool
            Hand mask of that image.
        intrinsics : Intrinsics
            Its camera.
        joints : ndarray of shape (21, 3), float32, mm
            The baseline with the detected fingers put in.
        update : list of int
            The joints to vote on.

        Returns
        -------
        (joints, refined, spread)
            ``joints`` (21, 3) mm; ``refined`` (21,) bool: the joints that won votes;
            ``spread`` (21,) float32: how far their votes spread, mm.
        """
        voting = self.config.voting
        votes = vote_joints(self.voting, depth_mm, mask, intrinsics, joints, np.array(update),
                            voting)
        joints = shift_along_fingers(votes.joints_mm, votes.refined, voting.axial_shift_mm,
                                     voting.axial_shift_per_px,
                                     0.5 * (intrinsics.fx + intrinsics.fy))
        return joints, votes.refined, votes.spread_mm

    def _refined_answer(self, depth_mm: np.ndarray, intrinsics: Intrinsics, segment,
                        baseline: np.ndarray, timings: dict[str, float]
                        ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """The baseline refined on the stretched fingers: detect, name, place, vote, clamp.

        Parameters
        ----------
        depth_mm : ndarray of shape (H, W), float32, mm
            The processed image.
        intrinsics : Intrinsics
            Its camera.
        segment : HandSegment
            The hand found in it.
        baseline : ndarray of shape (21, 3), float32, mm
            The cascade's joints.
        timings : dict
            Gains 'finger_detection' and 'voting' (ms).

        Returns
        -------
        (joints, refined, spread, stretched)
            As :func:`_baseline_answer`; ``joints`` clamped to the frustum. A joint whose vote
            is not finite keeps its pre-vote position, unrefined (:func:`_keep_finite_votes`).
        """
        config = self.config
        t2 = time.perf_counter()
        joints, refined, spread, stretched = _baseline_answer(baseline)
        detected = self._stretched_fingers(depth_mm, intrinsics, segment, baseline)
        assigned = self._name_fingers(detected, baseline)
        t3 = time.perf_counter()
        timings['finger_detection'] = (t3 - t2) * 1e3
        update = _place_named_fingers(assigned, joints, stretched)
        if update:
            voted, refined, spread = self._voted_joints(depth_mm, segment.mask, intrinsics,
                                                        joints, update)
            joints, refined, spread = _keep_finite_votes(voted, joints, refined, spread)
        timings['voting'] = (time.perf_counter() - t3) * 1e3
        joints = clamp_to_frustum(joints, intrinsics, config.near_mm, config.far_mm)
        return joints, refined, spread, stretched

    def track_mm(self, depth_mm: np.ndarray, intrinsics: Intrinsics,
                 refine: bool | None = None) -> TrackResult:
        """Track the hand in a depth image in millimetres.

        Parameters
        ----------
        depth_mm : ndarray of shape (H, W), float32 (or any integer or float dtype)
            Depth, mm; 0 or non-finite marks invalid pixels.
        intrinsics : Intrinsics
            Must match the image size.
        refine : bool, optional
            Override ``config.refine`` for this call.

        Returns
        -------
        TrackResult
            "No hand" with the reason for an image of another shape or size, or of another
            dtype (bool, complex, object).
        """
        config = self.config
        refine = config.refine if refine is None else refine
        timings: dict[str, float] = {}
        t0 = time.perf_counter()
        full_shape = np.shape(depth_mm)
        prepared, reason = self._segment_and_baseline(depth_mm, intrinsics, timings)
        if prepared is None:
            return TrackResult.no_hand(reason, timings)
        depth_mm, intrinsics, segment, baseline, factor = prepared
        if refine:
            joints, refined, spread, stretched = self._refined_answer(
                depth_mm, intrinsics, segment, baseline, timings)
        else:
            joints, refined, spread, stretched = _baseline_answer(baseline)
        confidence = _joint_confidence(joints, segment.mask, intrinsics, refined, spread)
        mask = _mask_at_input_size(segment.mask, factor, full_shape)
        timings['total'] = (time.perf_counter() - t0) * 1e3
        return TrackResult(hand=True, joints_mm=joints.astype(np.float32), stretched=stretched,
                           confidence=confidence, refined=refined, mask=mask,
                           timings_ms=timings, baseline_joints_mm=baseline)
