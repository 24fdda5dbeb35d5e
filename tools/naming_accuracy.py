# Copyright 2026 The ihpe_ros authors. Licensed under the Apache License, Version 2.0.
"""How well the shipped finger namer and the paper's Eq. 3 name the detected stretched fingers.

    python tools/naming_accuracy.py --subjects 8 --frames-per-gesture 12 --seed 8008

Renders live-like frames (body, table and objects; both cameras, as ``ihpe-ros evaluate
--synthetic --scene --cameras both``), runs the tracker's segmentation, cascade, detector and
verifier on each, and names the detected fingers both ways. Naming accuracy counts the detected
fingers whose tip is within 25 mm of a true stretched fingertip (one to one) and that get that
finger's name; precision and recall are the identity-aware detection scores of the experiment,
here over every frame (the stretched fingers of a frame without a hand found count as missed,
where ``ihpe-ros evaluate`` leaves such frames out). Prints JSON.
"""

from __future__ import annotations

import argparse
import json

import live_set

from ihpe_ros.commands.train import naming_with_and_without
from ihpe_ros.tracker import HandTracker


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    live_set.add_arguments(parser)
    args = parser.parse_args()
    tracker = HandTracker(args.models)
    if tracker.namer is None:
        parser.error('the model folder holds no finger namer')
    frames = live_set.frames(args)
    out = naming_with_and_without(tracker, tracker.namer, list(frames))
    print(json.dumps(out, indent=1))
    return 0


if __name__ == '__main__':
    raise SystemExit(main())
