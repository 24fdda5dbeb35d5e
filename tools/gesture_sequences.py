# Copyright 2026 The ihpe_ros authors. Licensed under the Apache License, Version 2.0.
"""Gesture events of the tracker and gestures node on folders of synthetic sequences.

    python tools/gesture_sequences.py msg_samples /tmp/seq_s2 /tmp/seq_s3
    python tools/gesture_sequences.py msg_samples --set zoom_start_mm=0 --set zoom_min_spread_mm=20

Each folder is laid out as ``ihpe-ros synth --format bag`` writes it (``click/``, ``zoom/``,
``wave/`` bags, each with its ``KIND.script.json``), e.g. ``ihpe-ros synth --format bag --subjects
8 --seed 2 --out /tmp/seq_s2``. The tracker (shipped models, or ``--models DIR``) runs once over
every frame; the gesture detector then runs with the defaults and with each ``--set`` variant.
Prints, per variant: the clicks and zoom messages of every click, zoom and wave sequence, the zoom
scale at the widest spread of each zoom sequence (the script's ``spread_end``), and the totals that
should be zero (zoom messages on click and wave sequences, clicks on zoom and wave sequences).
"""

from __future__ import annotations

import argparse
import json
from dataclasses import replace
from pathlib import Path

import numpy as np

from ihpe_ros.bagio import BagSource
from ihpe_ros.camera import Intrinsics
from ihpe_ros.joints import FINGERTIPS
from ihpe_ros.ros.gestures import ClickEvent, Fingertips, GestureConfig, GestureDetector, ZoomEvent
from ihpe_ros.ros.image_codec import decode_depth
from ihpe_ros.tracker import HandTracker

KINDS = ('click', 'zoom', 'wave')


def track_sequence(tracker: HandTracker, folder: Path, kind: str) -> list[Fingertips | None]:
    """The tracker's fingertips (None without a hand) on every depth frame of one sample bag."""
    script = json.loads((folder / f'{kind}.script.json').read_text())
    k = script['intrinsics']
    intrinsics = Intrinsics(k['fx'], k['fy'], k['cx'], k['cy'], k['width'], k['height'])
    tips: list[Fingertips | None] = []
    with BagSource(folder / kind) as source:
        for raw in source.messages():
            if raw.topic != script['depth_topic']:
                continue
            result = tracker.track_mm(decode_depth(source.deserialize(raw)), intrinsics)
            tips.append(Fingertips(raw.timestamp, 'f',
                                   np.asarray(result.joints_mm, float)[FINGERTIPS],
                                   np.asarray(result.stretched, bool)) if result.hand else None)
    return tips


def gesture_events(tips: list[Fingertips | None], config: GestureConfig) -> list:
    detector = GestureDetector(config)
    return [event for frame in tips for event in detector.update(frame)]


def parse_setting(text: str) -> tuple[str, float]:
    name, _, value = text.partition('=')
    if name not in GestureConfig.__dataclass_fields__ or not value:
        raise argparse.ArgumentTypeError(f'expected NAME=VALUE with a GestureConfig field, '
                                         f'got {text!r}')
    return name, float(value)


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument('folders', nargs='+', type=Path)
    parser.add_argument('--models', type=Path, default=None,
                        help='model folder (default: the shipped models)')
    parser.add_argument('--set', dest='settings', action='append', type=parse_setting,
                        default=[], metavar='NAME=VALUE',
                        help='a variant of the gesture defaults (repeatable; all at once)')
    args = parser.parse_args()
    tracker = HandTracker(args.models)
    runs = {(folder, kind): track_sequence(tracker, folder, kind)
            for folder in args.folders for kind in KINDS}
    variants = {'defaults': GestureConfig()}
    if args.settings:
        base = GestureConfig()
        typed = {n: type(getattr(base, n))(v) for n, v in args.settings}
        variants[' '.join(f'{n}={v}' for n, v in typed.items())] = replace(base, **typed)
    for name, config in variants.items():
        print(f'== {name}')
        wrong_zooms = wrong_clicks = 0
        for (folder, kind), tips in runs.items():
            events = gesture_events(tips, config)
            clicks = [e for e in events if isinstance(e, ClickEvent)]
            zooms = [e for e in events if isinstance(e, ZoomEvent)]
            line = f'{str(folder):40s} {kind:5s} clicks {len(clicks):2d}  zooms {len(zooms):3d}'
            if kind == 'zoom':
                script = json.loads((folder / 'zoom.script.json').read_text())
                peak = next(p['stamp_ns'] for p in script['phases'] if p['event'] == 'spread_end')
                at_peak = min(zooms, key=lambda e: abs(e.stamp_ns - peak)).scale if zooms else 0
                line += f'  scale at the widest spread {at_peak:.2f}'
            if kind != 'zoom':
                wrong_zooms += len(zooms)
            if kind != 'click':
                wrong_clicks += len(clicks)
            print(line)
        print(f'zoom messages on click and wave sequences: {wrong_zooms}; '
              f'clicks on zoom and wave sequences: {wrong_clicks}')
    return 0


if __name__ == '__main__':
    raise SystemExit(main())
