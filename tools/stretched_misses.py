# Copyright 2026 The ihpe_ros authors. Licensed under the Apache License, Version 2.0.
"""Where the stretched-fingertip error of the tracker comes from, finger by finger.

    python tools/stretched_misses.py --seed 8008      # the README's live-like held-out set

Renders the live-like frames of held-out subject 8 (body, table and objects; both cameras, as
``ihpe-ros evaluate --synthetic --scene --cameras both``), tracks them, and sorts every truly
stretched finger of a frame with a hand found into one case:

* ``refined``: reported stretched, its tip within ``--near-mm`` (20) of the true tip;
* ``misplaced``: reported stretched, its tip farther off (a wrong name, or a wrong detection);
* missed (not reported stretched), by the step that lost it:

  * ``named as another finger``: a tip reported stretched under another name lies within
    ``--found-mm`` (15) of this finger's true tip: the detector found it, the naming gave it away;
  * ``rejected by the verifier``: a candidate of the verifier's loose detector has its contour
    tip within ``--found-mm`` of the true tip, and the verifier dropped it;
  * ``not on the outline``: the true tip, projected, lies more than ``--outline-mm`` (12) from the
    hand mask's outline (hidden behind the hand, lost with the mask, or inside the silhouette);
  * ``no candidate``: on the outline, but the contour scan made no candidate there (not a
    maximum of the distance to the palm centre, not sharp, too near the palm, too wide...).

For each case: the count, the mean tip error (mm) and its share of the mean over all stretched
tips (mm, so the shares add up to that mean). Prints JSON.
"""

from __future__ import annotations

import argparse
import json

import cv2
import live_set
import numpy as np

from ihpe_ros.finger_verifier import CANDIDATE_PARAMS
from ihpe_ros.fingers import detect_stretched_fingers
from ihpe_ros.joints import FINGERTIPS
from ihpe_ros.tracker import HandTracker

CASES = ('refined', 'misplaced', 'named as another finger', 'rejected by the verifier',
         'not on the outline', 'no candidate')


def _nearest(points: np.ndarray, target: np.ndarray) -> float:
    """Distance from ``target`` (D,) to the nearest of ``points`` (N, D)."""
    return float(np.min(np.linalg.norm(points - target, axis=1)))


def frame_cases(tracker: HandTracker, frame, near_mm: float, found_mm: float,
                outline_mm: float) -> list[tuple[str, float]] | None:
    """``(case, tip error mm)`` of each truly stretched finger of a frame; None without a hand.

    The tracker's own steps are rerun on the processed (decimated) frame for the outline and
    the loose candidates, so pixel distances are those the detector worked with.
    """
    depth = frame.depth_mm.astype(np.float32)
    result = tracker.track_mm(depth, frame.intrinsics)
    if not result.hand or frame.stretched is None:
        return None
    prepared, _ = tracker._segment_and_baseline(depth, frame.intrinsics, {})
    if prepared is None:
        return None
    work_depth, work_intr, segment, _, _ = prepared
    truth = np.asarray(frame.joints_mm, np.float64)[FINGERTIPS]
    ours = np.asarray(result.joints_mm, np.float64)[FINGERTIPS]
    reported = np.asarray(result.stretched, bool)
    # The loose detector the tracker's verifier judges (the shipped verifier's own settings).
    loose = tracker.verifier.candidate_params if tracker.verifier is not None else CANDIDATE_PARAMS
    candidates = detect_stretched_fingers(segment.mask, work_depth, work_intr, loose,
                                          segment.palm_center_uv)
    candidate_uv = np.array([c.contour_tip_uv for c in candidates], np.float64).reshape(-1, 2)
    contours, _ = cv2.findContours(segment.mask.astype(np.uint8), cv2.RETR_EXTERNAL,
                                   cv2.CHAIN_APPROX_NONE)
    outline = (np.concatenate(contours).reshape(-1, 2).astype(np.float64) if contours
               else np.zeros((0, 2)))
    truth_uv = work_intr.project(truth)[:, :2]
    out = []
    for finger in np.flatnonzero(np.asarray(frame.stretched, bool)):
        error = float(np.linalg.norm(ours[finger] - truth[finger]))
        mm_per_px = truth[finger, 2] / (0.5 * (work_intr.fx + work_intr.fy))
        if reported[finger]:
            out.append(('refined' if error <= near_mm else 'misplaced', error))
            continue
        others = ours[reported]
        if others.size and _nearest(others, truth[finger]) <= found_mm:
            case = 'named as another finger'
        elif (candidate_uv.size
              and _nearest(candidate_uv, truth_uv[finger]) * mm_per_px <= found_mm):
            case = 'rejected by the verifier'
        elif not outline.size or _nearest(outline, truth_uv[finger]) * mm_per_px > outline_mm:
            case = 'not on the outline'
        else:
            case = 'no candidate'
        out.append((case, error))
    return out


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    live_set.add_arguments(parser)
    parser.add_argument('--near-mm', type=float, default=20.0)
    parser.add_argument('--found-mm', type=float, default=15.0)
    parser.add_argument('--outline-mm', type=float, default=12.0)
    args = parser.parse_args()
    cv2.setNumThreads(1)
    tracker = HandTracker(args.models)
    frames = live_set.frames(args)
    rows: list[tuple[str, float]] = []
    n_frames = n_hands = 0
    for frame in frames:
        n_frames += 1
        cases = frame_cases(tracker, frame, args.near_mm, args.found_mm, args.outline_mm)
        if cases is not None:
            n_hands += 1
            rows.extend(cases)
    errors = np.array([e for _, e in rows], np.float64)
    total = max(len(rows), 1)
    report = {'frames': n_frames, 'frames_with_hand': n_hands, 'stretched_fingers': len(rows),
              'stretched_tip_mean_mm': round(float(errors.mean()), 2) if rows else None,
              'cases': {}}
    for case in CASES:
        e = np.array([err for c, err in rows if c == case], np.float64)
        report['cases'][case] = {'fingers': int(e.size),
                                 'mean_mm': round(float(e.mean()), 2) if e.size else None,
                                 'share_of_mean_mm': round(float(e.sum()) / total, 2)}
    print(json.dumps(report, indent=1))
    return 0


if __name__ == '__main__':
    raise SystemExit(main())
