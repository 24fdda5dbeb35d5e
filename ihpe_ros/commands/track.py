# Copyright 2026 The ihpe_ros authors. Licensed under the Apache License, Version 2.0.
"""``ihpe-ros track``: run the tracker on one depth image file."""

from __future__ import annotations

import argparse
import math
import os

from ihpe_ros.commands import refuse_overwrites

HELP = 'track the hand in one depth image file and print (or save) the joints'

#: Image formats: name -> help text.
FORMATS = {
    'png16': '16-bit PNG, depth = value x --depth-scale mm (1 by default)',
    'nyu': 'NYU Kinect PNG, depth = G*256 + B mm',
    'msra-bin': 'MSRA15 .bin file (header + float32 box, mm)',
}


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument('image', help='depth image file')
    parser.add_argument('--format', choices=sorted(FORMATS), default=None,
                        help='image format: ' + '; '.join(f'{k}: {v}' for k, v in FORMATS.items())
                        + ' (default: from the file name: .bin -> msra-bin, otherwise png16)')
    parser.add_argument('--depth-scale', type=float, default=1.0, metavar='MM_PER_UNIT',
                        help='millimetres per stored unit for png16 (e.g. 0.125 for SR305)')
    for name in ('fx', 'fy', 'cx', 'cy'):
        parser.add_argument(f'--{name}', type=float, default=None,
                            help=f'camera {name} in pixels (default: the dataset camera for '
                                 'msra-bin/nyu and 320x240 images)')
    parser.add_argument('--models', default=None, metavar='DIR',
                        help='model folder (default: the shipped models)')
    parser.add_argument('--no-refine', action='store_true',
                        help='baseline only: skip the stretched-finger refinement')
    parser.add_argument('--json', default=None, metavar='OUT', help='write the result as JSON')
    parser.add_argument('--overlay', default=None, metavar='PNG',
                        help='write the skeleton and stretched tips over the depth as PNG')


def load_depth_image(path: str, image_format: str | None, depth_scale: float):
    """Read a depth image file as (H, W) float32 mm; returns (depth_mm, format used)."""
    import cv2
    import numpy as np

    from ihpe_ros.datasets.msra import read_msra_bin
    from ihpe_ros.datasets.nyu import read_nyu_depth
    from ihpe_ros.errors import ImageDecodeError

    if not os.path.isfile(path):
        raise ImageDecodeError(f'{path!r} does not exist or is not a file')
    if image_format is None:
        image_format = 'msra-bin' if path.lower().endswith('.bin') else 'png16'
    if not (math.isfinite(depth_scale) and depth_scale > 0):
        raise ImageDecodeError(f'--depth-scale must be a positive number, got {depth_scale!r}')
    if image_format != 'png16' and depth_scale != 1.0:
        raise ImageDecodeError(f'--depth-scale applies to png16 images only; {image_format} '
                               f'files hold depth in mm')
    if image_format == 'msra-bin':
        with open(path, 'rb') as stream:
            magic = stream.read(8)
        if magic.startswith(b'\x89PNG'):
            raise ImageDecodeError(f'{path!r} is a PNG, not an MSRA15 .bin file: give --format '
                                   f'png16 (16-bit depth) or nyu')
        depth, _ = read_msra_bin(path)
        return depth.astype(np.float32), image_format
    if image_format == 'nyu':
        return read_nyu_depth(path).astype(np.float32), image_format
    raw = cv2.imread(path, cv2.IMREAD_UNCHANGED)
    if raw is None:
        raise ImageDecodeError(f'cannot read {path!r} as an image')
    if raw.ndim != 2 or raw.dtype != np.uint16:
        raise ImageDecodeError(f'{path!r}: expected a single-channel 16-bit PNG, got '
                               f'{raw.dtype} with shape {raw.shape}')
    return raw.astype(np.float32) * np.float32(depth_scale), image_format


def intrinsics_for(args: argparse.Namespace, image_format: str, width: int, height: int):
    """The camera of the image: explicit flags, else the dataset camera where there is one."""
    from ihpe_ros.camera import MSRA_INTRINSICS, NYU_INTRINSICS, Intrinsics
    from ihpe_ros.errors import IntrinsicsError

    given = [args.fx, args.fy, args.cx, args.cy]
    if all(v is not None for v in given):
        camera = Intrinsics(args.fx, args.fy, args.cx, args.cy, width, height)
        problem = camera.principal_point_problem()
        if problem:
            raise IntrinsicsError(f'--cx/--cy: {problem}')
        return camera
    if any(v is not None for v in given):
        raise IntrinsicsError('give all of --fx --fy --cx --cy, or none')
    if image_format == 'nyu' and (width, height) in ((640, 480), (320, 240)):
        return NYU_INTRINSICS.scaled(width / 640)     # (NYU's own camera, binned at 320x240)
    if (width, height) == (320, 240):
        return MSRA_INTRINSICS
    raise IntrinsicsError(f'no default camera for a {width}x{height} {image_format} image: '
                          'give --fx --fy --cx --cy')


def result_to_json(result) -> dict:
    """The JSON form of a TrackResult (joints in mm, camera optical frame)."""
    return {
        'hand': bool(result.hand),
        'reason': result.reason,
        'joints_mm': [[round(float(c), 3) for c in joint] for joint in result.joints_mm],
        'stretched': [bool(s) for s in result.stretched],
        'refined': [bool(r) for r in result.refined],
        'confidence': [round(float(c), 3) for c in result.confidence],
        'timings_ms': {k: round(float(v), 3) for k, v in result.timings_ms.items()},
        'joint_order': 'msra21',
        'frame': 'camera optical frame (x right, y down, z forward), mm',
    }


def run(args: argparse.Namespace) -> int:
    import json

    import cv2
    import numpy as np

    from ihpe_ros.errors import IhpeError
    from ihpe_ros.joints import FINGER_NAMES, FINGERTIPS
    from ihpe_ros.overlay import render_overlay
    from ihpe_ros.tracker import HandTracker

    check_outputs(args)
    depth_mm, image_format = load_depth_image(args.image, args.format, args.depth_scale)
    intrinsics = intrinsics_for(args, image_format, depth_mm.shape[1], depth_mm.shape[0])
    tracker = HandTracker(args.models)
    result = tracker.track_mm(depth_mm, intrinsics, refine=not args.no_refine)
    if result.hand:
        names = [name for name, s in zip(FINGER_NAMES, result.stretched) if s]
        print(f'hand found; stretched fingers: {", ".join(names) or "none"}; '
              f'{result.timings_ms.get("total", 0.0):.2f} ms')
        for name, tip in zip(FINGER_NAMES, result.joints_mm[FINGERTIPS]):
            print(f'  {name:>6} tip  x {tip[0]:8.1f}  y {tip[1]:8.1f}  z {tip[2]:8.1f} mm')
    else:
        print(f'no hand: {result.reason}')
        valid = depth_mm[np.isfinite(depth_mm) & (depth_mm > 0)]
        near, far = (tracker.config.segmentation.min_depth_mm,
                     tracker.config.segmentation.max_depth_mm)
        if valid.size:
            lo, hi = np.percentile(valid, [1, 99])
            outside = hi < near or lo > far
            scaled = image_format == 'png16'
            print(f'  the image holds depths of {lo:.0f} to {hi:.0f} mm (1st to 99th percentile)'
                  + (f' after --depth-scale {args.depth_scale:g}' if scaled else '')
                  + f'; the tracker looks for a hand at {near:.0f} to {far:.0f} mm'
                  + (' (is the scale right?)' if outside and scaled else ''))
    if args.json:
        try:
            with open(args.json, 'w', encoding='utf-8') as stream:
                json.dump(result_to_json(result), stream, indent=1)
        except OSError as err:
            raise IhpeError(f'cannot write --json {args.json!r}: {err}') from err
    if args.overlay and not cv2.imwrite(args.overlay, render_overlay(depth_mm, result,
                                                                     intrinsics)):
        raise IhpeError(f'cannot write --overlay {args.overlay!r}')
    return 0


def check_outputs(args: argparse.Namespace) -> None:
    """Refuse output paths that cannot be written, before any work (IhpeError)."""
    import cv2

    from ihpe_ros.errors import IhpeError

    outputs = {'--json': args.json, '--overlay': args.overlay}
    refuse_overwrites({args.image: 'the input image'}, outputs)
    for flag, path in outputs.items():
        if path is None:
            continue
        if not path:
            raise IhpeError(f'{flag}: an empty path')
        folder = os.path.dirname(os.path.abspath(path))
        if not os.path.isdir(folder) or os.path.isdir(path):
            raise IhpeError(f'{flag} {path!r}: ' + ('is a folder' if os.path.isdir(path) else
                                                    f'its folder {folder!r} does not exist'))
    if args.overlay is not None and not cv2.haveImageWriter(args.overlay):
        raise IhpeError(f'--overlay {args.overlay!r}: OpenCV writes no image of that kind; '
                        'give a .png file')
