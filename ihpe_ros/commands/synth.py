# Copyright 2026 The ihpe_ros authors. Licensed under the Apache License, Version 2.0.
"""``ihpe-ros synth``: render synthetic labelled depth hands to MSRA15 / ICVL folders or bags."""

from __future__ import annotations

import argparse

from ihpe_ros.commands import fraction, image_side, nonnegative_int

HELP = 'render synthetic depth hands with exact labels (MSRA15, ICVL or rosbag2 output)'

BAG_KINDS = ('click', 'zoom', 'wave')


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument('--format', choices=('msra', 'icvl', 'bag'), default='msra',
                        help='output layout (default msra)')
    parser.add_argument('--out', help='output folder (required unless --bench)')
    parser.add_argument('--subjects', default='0,1,2,3,4,5,6,7,8',
                        help='comma-separated subject ids 0..8 (default all nine); --format bag '
                             'renders its sequences with the first one')
    parser.add_argument('--frames-per-gesture', type=int, default=20,
                        help='frames per subject and gesture (default 20)')
    parser.add_argument('--gestures', default='',
                        help="comma-separated gesture names: the 17 MSRA15 gestures (the default) "
                             "and the gestures node's click and zoom poses")
    parser.add_argument('--random-poses', type=fraction, default=0.0,
                        help='fraction of frames replaced by free random poses (default 0)')
    parser.add_argument('--seed', type=nonnegative_int, default=0, help='random seed (default 0)')
    parser.add_argument('--width', type=image_side, default=None,
                        help='image width, 1 to 4096 pixels')
    parser.add_argument('--height', type=image_side, default=None,
                        help='image height, 1 to 4096 pixels')
    parser.add_argument('--fx', type=float, default=None, help='focal length x, pixels')
    parser.add_argument('--fy', type=float, default=None, help='focal length y, pixels')
    parser.add_argument('--cx', type=float, default=None, help='principal point x, pixels')
    parser.add_argument('--cy', type=float, default=None, help='principal point y, pixels')
    parser.add_argument('--realsense', action='store_true',
                        help='random RealSense-like 640x480 intrinsics per frame (fx 380-620)')
    parser.add_argument('--scene', action='store_true',
                        help='add torso, table, ball and wall behind/below the hand (--format '
                             'bag always does)')
    parser.add_argument('--no-noise', action='store_true', help='perfect sensor (no effects)')
    parser.add_argument('--jobs', type=int, default=1, help='worker processes (default 1)')
    parser.add_argument('--preview', metavar='PNG', default=None,
                        help='also write a contact sheet of random frames to PNG')
    parser.add_argument('--bench', action='store_true',
                        help='print frames/s at 320x240 and 640x480 on one core and the size '
                             'of a 10k-frame MSRA-format dataset, then exit')
    parser.add_argument('--kinds', default=','.join(BAG_KINDS),
                        help='--format bag: sequences to write (default click,zoom,wave)')
    parser.add_argument('--seconds', type=float, default=3.5,
                        help='--format bag: length of each sequence, s (default 3.5)')
    parser.add_argument('--storage', choices=('mcap', 'sqlite3'), default='mcap',
                        help='--format bag: rosbag2 storage (default mcap)')
    parser.add_argument('--no-compression', action='store_true',
                        help='--format bag: no zstd message compression')


def _intrinsics(args: argparse.Namespace, default):
    from ihpe_ros.camera import Intrinsics
    if args.realsense:
        from ihpe_ros.synth import REALSENSE
        return REALSENSE
    if all(v is None for v in (args.width, args.height, args.fx, args.fy, args.cx, args.cy)):
        return default
    width = args.width or default.width
    height = args.height or default.height
    scale = width / default.width
    fx = args.fx if args.fx is not None else default.fx * scale
    fy = args.fy if args.fy is not None else fx
    cx = args.cx if args.cx is not None else (width - 1) / 2.0 if width != default.width \
        else default.cx
    cy = args.cy if args.cy is not None else (height - 1) / 2.0 if height != default.height \
        else default.cy
    camera = Intrinsics(fx, fy, cx, cy, width, height)
    problem = _unrenderable(camera)
    if problem:
        from ihpe_ros.errors import IhpeError
        raise IhpeError(f'--fx/--fy/--cx/--cy/--width/--height: {problem}')
    return camera


#: Focal lengths the synthetic hand can be rendered through (:func:`_unrenderable`).
_MIN_FOCAL_PX = 45.0
_MAX_FOCAL_PER_SIDE = 4.0


def _unrenderable(camera) -> str:
    """Why frames rendered through ``camera`` would not show a usable hand, or ''.

    The engine puts the hand near the optical axis, 250 to 900 mm away: the principal point
    must lie in the image, a palm (~80 mm) at 900 mm must span at least 4 pixels (focal length
    at least 45 px), and at 250 mm must fit in the image (focal length at most 4 times the
    shorter side).
    """
    if not (0.0 <= camera.cx <= camera.width - 1 and 0.0 <= camera.cy <= camera.height - 1):
        return (f'principal point ({camera.cx:g}, {camera.cy:g}) outside the {camera.width}x'
                f'{camera.height} image: the hand, placed on the optical axis, would be off it')
    low, high = min(camera.fx, camera.fy), max(camera.fx, camera.fy)
    if low < _MIN_FOCAL_PX:
        return f'focal length {low:g} px < {_MIN_FOCAL_PX:g}: a hand 900 mm away would be a speck'
    side = min(camera.width, camera.height)
    if high > _MAX_FOCAL_PER_SIDE * side:
        return (f'focal length {high:g} px > {_MAX_FOCAL_PER_SIDE:g} x {side} px: a hand 250 mm '
                f'away would not fit in the image')
    return ''


def _subjects(text: str) -> list[int]:
    """``--subjects`` as the engine's subject ids (:func:`evaluate.synthetic_subjects`)."""
    from ihpe_ros.commands.evaluate import synthetic_subjects
    return [int(s) for s in synthetic_subjects([text])]


def to_icvl_frame(frame):
    """The frame with ICVL16 joints (ICVL's palm joint = mean of the wrist and the 4 MCPs)."""
    import dataclasses

    import numpy as np

    from ihpe_ros.joints import ICVL16, MSRA21, convert_joints
    j = convert_joints(frame.joints_mm, MSRA21, ICVL16)
    j[0] = frame.joints_mm[[0, 1, 5, 9, 13]].mean(axis=0)
    name = f'P{frame.subject}/{frame.gesture}/{frame.name.rsplit("/", 1)[-1]}.png'
    return dataclasses.replace(frame, joints_mm=j.astype(np.float32), layout=ICVL16, name=name)


def bench() -> dict:
    """Frames/s at 320x240 (MSRA camera) and 640x480 (RealSense-like) on this process's core,
    and the estimated on-disk size of a 10k-frame MSRA-format dataset."""
    import tempfile
    import time
    from pathlib import Path

    from ihpe_ros.camera import MSRA_INTRINSICS, Intrinsics
    from ihpe_ros.synth import generate_frames
    out = {}
    cams = {'320x240': MSRA_INTRINSICS, '640x480': Intrinsics(480.0, 480.0, 319.5, 239.5, 640,
                                                              480)}
    for label, intr in cams.items():
        list(generate_frames(range(9), 1, seed=99, intrinsics=intr))   # warm up (templates)
        best = 0.0
        # Best of three runs of all 9 subjects x 17 gestures x k frames: robust to other load.
        k = 1 if intr.width > 320 else 2
        for rep in range(3):
            t0 = time.perf_counter()
            n = sum(1 for _ in generate_frames(range(9), k, seed=rep, intrinsics=intr))
            best = max(best, n / (time.perf_counter() - t0))
        out[f'fps_{label}'] = best
    sample = list(generate_frames(range(9), 2, seed=7))
    try:
        from ihpe_ros.datasets.msra import MsraWriter
    except ImportError:
        MsraWriter = None
    if MsraWriter is not None:
        with tempfile.TemporaryDirectory() as tmp:
            with MsraWriter(Path(tmp)) as w:
                for f in sample:
                    w.write(f)
            size = sum(p.stat().st_size for p in Path(tmp).rglob('*') if p.is_file())
        out['msra_bytes_per_frame'] = size / len(sample)
    else:
        import numpy as np
        per = []
        for f in sample:
            ys, xs = np.nonzero(f.mask)
            per.append(24 + 4 * (np.ptp(xs) + 1) * (np.ptp(ys) + 1) + 63 * 9 + 10)
        out['msra_bytes_per_frame'] = float(np.mean(per))
    out['msra_10k_mb'] = out['msra_bytes_per_frame'] * 10_000 / 1e6
    return out


def run(args: argparse.Namespace) -> int:
    from ihpe_ros.errors import IhpeError

    if args.bench:
        _print_bench(bench())
        return 0
    if not args.out and not args.preview:
        raise IhpeError('--out DIR is required (or --preview PNG, or --bench)')
    subjects = _subjects(args.subjects)
    if args.frames_per_gesture < 1:
        raise IhpeError(f'--frames-per-gesture must be >= 1, got {args.frames_per_gesture}')
    if args.jobs < 1:
        raise IhpeError(f'--jobs must be >= 1, got {args.jobs}')
    gestures = _gestures(args.gestures)
    noise = not args.no_noise
    if args.format == 'bag':
        _write_bags(args, subjects[0], noise)
    else:
        _write_frames(args, subjects, gestures, noise)
    return 0


def _print_bench(res: dict) -> None:
    """Print the :func:`bench` figures on one line."""
    print(f'synth: {res["fps_320x240"]:.0f} frames/s at 320x240, '
          f'{res["fps_640x480"]:.0f} frames/s at 640x480 (one core); '
          f'10k MSRA-format frames ~ {res["msra_10k_mb"]:.0f} MB '
          f'({res["msra_bytes_per_frame"] / 1e3:.1f} kB/frame)')


def _gestures(text: str) -> list[str]:
    """The gesture names of ``--gestures`` (default: the 17 MSRA15 gestures), checked."""
    from ihpe_ros.errors import IhpeError
    from ihpe_ros.synth import GESTURES
    from ihpe_ros.synth.poses import ALL_GESTURES
    gestures = [g for g in text.split(',') if g] or list(GESTURES)
    bad = [g for g in gestures if g not in ALL_GESTURES]
    if bad:
        raise IhpeError(f'--gestures: unknown {bad}; expected names from {list(ALL_GESTURES)}')
    return gestures


def _write_bags(args: argparse.Namespace, subject: int, noise: bool) -> None:
    """``--format bag``: one rosbag2 sequence (with its sidecars) per ``--kinds`` entry.

    Parameters
    ----------
    args : argparse.Namespace
    subject : int
        Hand shape of every sequence, 0 … 8.
    noise : bool
        Sensor effects.
    """
    import sys
    from pathlib import Path

    from ihpe_ros.errors import IhpeError
    from ihpe_ros.progress import Progress
    from ihpe_ros.synth.bag_export import BAG_INTRINSICS, write_sequence_bag
    if not args.out:
        raise IhpeError('--format bag needs --out DIR')
    kinds = [k for k in args.kinds.split(',') if k]
    bad = [k for k in kinds if k not in BAG_KINDS]
    if bad:
        raise IhpeError(f'--kinds: unknown {bad}; expected some of {list(BAG_KINDS)}')
    intr = _intrinsics(args, BAG_INTRINSICS)
    if isinstance(intr, str):
        raise IhpeError('--realsense draws intrinsics per frame; give --fx/--width for bags')
    with Progress(len(kinds), 'synth bags', unit='bags') as bar:
        for k in kinds:
            path = write_sequence_bag(Path(args.out), k, k, args.seed, storage=args.storage,
                                      compression=not args.no_compression, intrinsics=intr,
                                      seconds=args.seconds, subject=subject,
                                      scene=True, noise=noise)
            bar.update()
            print(f'wrote {path}', file=sys.stderr)


def _write_frames(args: argparse.Namespace, subjects: list[int], gestures: list[str],
                  noise: bool) -> None:
    """``--format msra`` / ``icvl``: labelled frames into a dataset folder (with ``--out``) and
    a contact sheet of up to 24 of them (with ``--preview``).

    Parameters
    ----------
    args : argparse.Namespace
    subjects : list of int
        Subject ids, 0 … 8.
    gestures : list of str
    noise : bool
        Sensor effects.
    """
    import random
    import sys
    from pathlib import Path

    from ihpe_ros.camera import MSRA_INTRINSICS
    from ihpe_ros.progress import Progress
    from ihpe_ros.synth import generate_frames
    intr = _intrinsics(args, MSRA_INTRINSICS)
    if args.out and (isinstance(intr, str) or not MSRA_INTRINSICS.same_camera(intr)):
        from ihpe_ros.errors import IhpeError
        # (The dataset layouts keep no camera: their readers take the dataset's, MSRA15's.)
        raise IhpeError(f'--format {args.format} frames are read back through the dataset '
                        'camera (fx 241.42, 320x240): no --fx/--width/--realsense with it; '
                        '--format bag keeps any camera in its CameraInfo')
    total = len(subjects) * len(gestures) * args.frames_per_gesture
    frames = generate_frames(subjects, args.frames_per_gesture, args.seed, intrinsics=intr,
                             scene=args.scene, noise=noise, gestures=gestures,
                             random_poses=args.random_poses, jobs=args.jobs)
    preview = []
    pick = set(random.Random(args.seed).sample(range(total), min(24, total)))
    writer = _dataset_writer(args.format, args.out) if args.out else None
    if writer is not None:
        writer.__enter__()
    try:
        with Progress(total, f'synth {args.format}', unit='frames') as bar:
            for i, frame in enumerate(frames):
                if writer is not None:
                    writer.write(frame if args.format == 'msra' else to_icvl_frame(frame))
                if i in pick:
                    preview.append(frame)
                bar.update()
    finally:
        if writer is not None:
            writer.__exit__(None, None, None)
    if args.preview:
        from ihpe_ros.synth.preview import write_contact_sheet
        write_contact_sheet(Path(args.preview), preview)
        print(f'wrote {args.preview}', file=sys.stderr)


def _dataset_writer(fmt: str, out: str):
    """The dataset writer of ``--format`` ``fmt`` into folder ``out``, not entered yet.

    Parameters
    ----------
    fmt : {'msra', 'icvl'}
    out : str
        ``--out``.

    Returns
    -------
    MsraWriter or IcvlWriter
        An ``IcvlWriter`` takes ICVL16 frames (:func:`to_icvl_frame`).
    """
    from pathlib import Path
    if fmt == 'msra':
        from ihpe_ros.datasets.msra import MsraWriter
        return MsraWriter(Path(out))
    from ihpe_ros.datasets.icvl import IcvlWriter
    return IcvlWriter(Path(out))
