# Copyright 2026 The ihpe_ros authors. Licensed under the Apache License, Version 2.0.
"""``ihpe-ros evaluate``: the paper's metrics for prediction files, or the tracker on a dataset.

Mode 1, ``--gt GT --pred PRED [--pred PRED2 ...]``: scores prediction files against ground truth.
Mode 2, ``--data DIR``: runs the tracker (baseline and refined) over a dataset.
"""

from __future__ import annotations

import argparse

from ihpe_ros.commands import (
    add_synthetic_view_arguments,
    nonnegative_int,
    positive_int,
    refuse_overwrites,
)

HELP = "Score hand-pose predictions with the paper's metrics (per joint, fingers, fingertips)."

_EPILOG = """\
inputs (recognised by content):
  - uvd label files, one frame per line, [name] u1 v1 d1 ... (ICVL 16, NYU 14, MSRA 21 joints);
    back-projected with the intrinsics the published evaluation used (icvl: 240.99 240.96 160 120,
    nyu: 588.03 587.07 320 240, msra: 241.42 241.42 160 120) unless --fx/--fy/--cx/--cy are given;
  - ihpe_ros result files (first line "# ihpe_ros joints v1"), any layout;
  - --format msra: a joint.txt (stretched.txt beside it is used) or an MSRA15 folder (P0 ... P8).
  Predictions in another layout than the ground truth are mapped to it where joints correspond.

output: a table on stdout; --json/--csv save it; --plots DIR writes per_joint.png,
  threshold_curve.png, per_finger.png and, with stretched-finger labels, per_finger_stretched.png.
  With one --pred the JSON is the summary itself (keys frames, mean_mm, per_joint_mm,
  all_fingers_mm, all_fingertips_mm, [stretched_fingers_mm, stretched_fingertips_mm], ...);
  with several, an object of method name -> summary.

examples:
  ihpe-ros evaluate --format icvl --gt msg_samples/sample_predictions/icvl_gt.txt \\
      --pred msg_samples/sample_predictions/icvl_v2v_posenet.txt --json out/eval.json
  ihpe-ros evaluate --data /data/msra --format msra --subjects 8 --json p8.json --plots p8/
      (baseline and refined tracker over a dataset; JSON keys baseline, refined, detection)
  ihpe-ros evaluate --synthetic --subjects 8 --scene --cameras both --json live.json
      (the same over frames rendered on the fly, live-camera-like)
"""


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.formatter_class = argparse.RawDescriptionHelpFormatter
    parser.epilog = _EPILOG
    mode = parser.add_mutually_exclusive_group(required=True)
    mode.add_argument('--gt', metavar='GT_FILE', help='ground-truth joints file (or MSRA folder)')
    mode.add_argument('--data', metavar='DIR',
                      help='run the tracker (baseline and refined) over this dataset')
    mode.add_argument('--synthetic', action='store_true',
                      help='run the tracker over frames rendered on the fly (live-camera-like '
                           'with --scene: body, table and objects behind the hand)')
    parser.add_argument('--pred', metavar='PRED_FILE', action='append',
                        help='prediction file; repeat to compare methods side by side')
    parser.add_argument('--name', action='append', metavar='NAME',
                        help='method name for each --pred (default: the file name)')
    parser.add_argument('--format', choices=('msra', 'icvl', 'nyu'),
                        help='dataset convention of the files (layout, intrinsics); required '
                             'with --gt and --data')
    parser.add_argument('--stretched', metavar='FILE',
                        help="stretched.txt with the ground truth's stretched-out flags")
    parser.add_argument('--subjects', nargs='+', metavar='S',
                        help='with --data msra: subjects to evaluate, e.g. 8 or P8')
    parser.add_argument('--labels', metavar='FILE',
                        help='with --data icvl: the label file (default labels.txt in DIR or '
                             'in the folder above it)')
    parser.add_argument('--models', metavar='DIR',
                        help='with --data: model folder (default: the shipped models)')
    synthetic = parser.add_argument_group('with --synthetic')
    synthetic.add_argument('--frames-per-gesture', type=positive_int, default=6,
                           help='frames per subject and gesture (default 6)')
    add_synthetic_view_arguments(synthetic)
    synthetic.add_argument('--seed', type=nonnegative_int, default=8008,
                           help='render seed (default 8008)')
    parser.add_argument('--json', metavar='OUT', help='write the metrics as JSON')
    parser.add_argument('--csv', metavar='OUT', help='write the metrics as CSV')
    parser.add_argument('--plots', metavar='DIR', help='write PNG figures into DIR')
    for axis, text in (('fx', 'focal length x'), ('fy', 'focal length y'),
                       ('cx', 'principal point x'), ('cy', 'principal point y')):
        parser.add_argument(f'--{axis}', type=float, help=f'{text} (pixels) for uvd files')


def run(args: argparse.Namespace) -> int:
    from ihpe_ros.errors import IhpeError

    _refuse_unused_options(args)
    _refuse_outputs_over_inputs(args)
    if args.synthetic:
        return run_on_dataset(args)
    if args.format is None:
        raise IhpeError('--format is required with --gt and --data')
    if args.data is not None:
        return run_on_dataset(args)
    return run_on_files(args)


#: The options of each mode; any other given (not None) is refused rather than ignored.
_FILE_ONLY = ('pred', 'name', 'stretched', 'fx', 'fy', 'cx', 'cy')
_DATASET_ONLY = ('subjects', 'labels', 'models')


def _refuse_unused_options(args: argparse.Namespace) -> None:
    """Raise IhpeError for an option the chosen mode would ignore."""
    from ihpe_ros.errors import IhpeError

    if args.gt is not None:
        mode, unused = '--gt', _DATASET_ONLY
    elif args.synthetic:
        mode, unused = '--synthetic', _FILE_ONLY + ('labels',)
        if args.format not in (None, 'msra'):
            raise IhpeError('--synthetic renders MSRA-layout frames: --format must be msra or '
                            'left out')
    else:
        mode, unused = '--data', _FILE_ONLY + (('labels',) if args.format == 'msra' else
                                               ('subjects',) if args.format == 'icvl' else ())
    given = [name for name in unused if getattr(args, name, None) is not None]
    if given:
        flags = ', '.join('--' + name for name in given)
        raise IhpeError(f'{flags} not used with {mode}'
                        + (f' --format {args.format}' if mode == '--data' else ''))


def _refuse_outputs_over_inputs(args: argparse.Namespace) -> None:
    """Raise IhpeError when --json or --csv names an input file or the other output."""
    inputs = [args.gt, args.stretched, args.labels, *(args.pred or [])]
    refuse_overwrites({p: p for p in inputs if p}, {'--json': args.json, '--csv': args.csv})


def _synthetic_frames(args: argparse.Namespace):
    """(frames, count) rendered for ``--synthetic``: subjects ``--subjects`` (default 8)."""
    from ihpe_ros.synth import generate_camera_mix

    return generate_camera_mix(synthetic_subjects(args.subjects), args.frames_per_gesture,
                               args.seed, cameras=args.cameras, scene=args.scene)


def synthetic_subjects(given: list[str] | None) -> list[str]:
    """``--subjects`` of ``--synthetic`` (default 8): ``8``, ``P8`` or ranges ``0-7``, each
    subject once, every one a subject of the engine; IhpeError otherwise."""
    from ihpe_ros.commands.train import parse_subjects
    from ihpe_ros.errors import IhpeError
    from ihpe_ros.synth.hand import NUM_SUBJECTS

    subjects = parse_subjects(','.join(str(s).lstrip('Pp') for s in (given or ['8'])))
    bad = [s for s in subjects if not (s.isdecimal() and int(s) < NUM_SUBJECTS)]
    if bad or not subjects:
        raise IhpeError(f'--subjects: the synthetic subjects are 0 to {NUM_SUBJECTS - 1}, got '
                        f'{bad or given}')
    return list(dict.fromkeys(str(int(s)) for s in subjects))


def _intrinsics(args: argparse.Namespace):
    from ihpe_ros.camera import Intrinsics
    from ihpe_ros.datasets.results import EVALUATION_INTRINSICS

    base = EVALUATION_INTRINSICS[args.format]
    given = {k: getattr(args, k, None) for k in ('fx', 'fy', 'cx', 'cy')}
    if all(v is None for v in given.values()):
        return base
    values = {k: (v if v is not None else getattr(base, k)) for k, v in given.items()}
    return Intrinsics(width=base.width, height=base.height, **values)


def _method_names(args: argparse.Namespace) -> list[str]:
    from pathlib import Path

    from ihpe_ros.errors import IhpeError

    if args.name and len(args.name) != len(args.pred):
        raise IhpeError(f'{len(args.name)} --name for {len(args.pred)} --pred')
    names = args.name or [Path(p).stem for p in args.pred]
    if len(set(names)) != len(names):
        raise IhpeError(f'method names must differ, got {names}; use --name')
    return names


def save_outputs(named: dict[str, dict], layout, args: argparse.Namespace,
                 extra: dict | None = None) -> None:
    """Print the table and write ``--json``, ``--csv`` and ``--plots`` for named summaries.

    With one method the JSON is its summary, with several an object name -> summary; ``extra``
    (e.g. ``{'detection': {...}}``) is merged into the JSON's top level.
    """
    from pathlib import Path

    from ihpe_ros.evaluation import format_table, write_report

    print(format_table(named))
    report = dict(next(iter(named.values())) if len(named) == 1 else named)
    report.update(extra or {})
    for out in (args.json, args.csv):
        if out:
            Path(out).parent.mkdir(parents=True, exist_ok=True)
    write_report(report, args.json, args.csv)
    if args.plots:
        from ihpe_ros import plots

        folder = Path(args.plots)
        folder.mkdir(parents=True, exist_ok=True)
        plots.plot_per_joint_errors(named, layout, folder / 'per_joint.png',
                                    title=f'Mean 3D error per joint ({layout.name})')
        plots.plot_threshold_curves(named, folder / 'threshold_curve.png')
        plots.plot_per_finger(named, folder / 'per_finger.png')
        stretched_png = folder / 'per_finger_stretched.png'
        if all('stretched_per_finger_mm' in s for s in named.values()):
            plots.plot_per_finger(named, stretched_png, stretched=True)
        elif stretched_png.exists():
            # (Left from an earlier run with labels, it would not match this run's numbers.)
            stretched_png.unlink()
            print(f'removed {stretched_png}: no stretched-finger labels in this run')
    written = [p for p in (args.json, args.csv, args.plots) if p]
    if written:
        print('wrote ' + ', '.join(written))


def _in_ground_truth_order(pred, pred_names, gt_names, pred_path, gt_path):
    """``pred`` (N, J, 3) with its rows in the ground truth's order of frame names.

    Without names on either side the rows are taken in order. IhpeError when the names are not
    the ground truth's.
    """
    from ihpe_ros.errors import IhpeError

    if pred_names is None or gt_names is None or list(pred_names) == list(gt_names):
        return pred
    row = {name: i for i, name in enumerate(pred_names)}
    if len(row) != len(pred_names) or len(set(gt_names)) != len(gt_names):
        raise IhpeError(f'frame names repeat in {pred_path} or {gt_path}: cannot pair the frames')
    absent = [name for name in gt_names if name not in row]
    known = set(gt_names)
    extra = [name for name in pred_names if name not in known]
    if absent or extra:
        raise IhpeError(f'{pred_path} and {gt_path} name different frames (e.g. '
                        f'{(absent or extra)[0]!r} is only in '
                        f'{gt_path if absent else pred_path})')
    return pred[[row[name] for name in gt_names]]


def _say_missing(named: dict[str, dict]) -> None:
    """One line per method with missing predictions, and one for joints not scored."""
    for name, summary in named.items():
        if summary.get('missing_predictions'):
            print(f"{name}: {summary['missing_predictions']} joint estimates missing (NaN) in "
                  f"{summary['frames_with_missing']} of {summary['frames']} frames: left out of "
                  f"the means, those frames fail every threshold of the curve")
    unscored = next(iter(named.values())).get('unscored_joints')
    if unscored:
        print(f"not scored (a prediction's layout has no such joint): {', '.join(unscored)}")


def run_on_files(args: argparse.Namespace) -> int:
    """Mode 1: score each ``--pred`` file against ``--gt``, on the joints every one gives."""
    import numpy as np

    from ihpe_ros.datasets.results import load_joints_and_names
    from ihpe_ros.errors import IhpeError
    from ihpe_ros.evaluation import scorable_joints, summarize
    from ihpe_ros.joints import convert_joints

    if not args.pred:
        raise IhpeError('--gt needs at least one --pred PRED_FILE')
    intrinsics = _intrinsics(args)
    gt, layout, stretched, gt_names = load_joints_and_names(args.gt, args.format, intrinsics,
                                                            args.stretched)
    preds, scored = {}, np.ones(layout.num_joints, bool)
    for name, pred_path in zip(_method_names(args), args.pred):
        pred, pred_layout, _, names = load_joints_and_names(pred_path, args.format, intrinsics)
        if pred_layout.name != layout.name:
            pred = convert_joints(pred, pred_layout, layout)
            scored &= scorable_joints(pred_layout, layout)
        if pred.shape != gt.shape:
            raise IhpeError(f'{pred_path} has {len(pred)} frames of {pred.shape[1]} joints, the '
                            f'ground truth {args.gt} has {len(gt)} of {gt.shape[1]}')
        preds[name] = _in_ground_truth_order(pred, names, gt_names, pred_path, args.gt)
    named = {name: summarize(gt, np.asarray(pred), layout, stretched, scored)
             for name, pred in preds.items()}
    save_outputs(named, layout, args)
    _say_missing(named)
    return 0


def run_on_dataset(args: argparse.Namespace) -> int:
    """Modes 2 and 3: baseline and refined tracker over ``--data`` or ``--synthetic`` frames."""
    from pathlib import Path

    from ihpe_ros.errors import IhpeError
    from ihpe_ros.experiment import run_experiment
    from ihpe_ros.progress import Progress
    from ihpe_ros.tracker import HandTracker

    root = Path(args.data or '.')
    if args.synthetic:
        frames, total = _synthetic_frames(args)
    elif not root.is_dir():
        raise IhpeError(f'--data {args.data!r} is not a folder')
    elif args.format == 'msra':
        from ihpe_ros.datasets.msra import iter_msra, read_msra_labels

        subjects = args.subjects
        total = len(read_msra_labels(root, subjects)[0])
        if total == 0:
            raise IhpeError(f'no MSRA15 frames found in {args.data!r} (subjects {subjects})')
        frames = iter_msra(root, subjects)
    elif args.format == 'icvl':
        from ihpe_ros.datasets.icvl import default_label_file, iter_icvl

        label_file = args.labels or default_label_file(root)
        frames = iter_icvl(root, label_file)
        total = 0     # unknown: streamed
    else:
        raise IhpeError('evaluate --data supports --format msra and icvl')
    tracker = HandTracker(args.models)
    with Progress(total, desc='tracking') as progress:
        result = run_experiment(frames, tracker, progress)
    report = result.report()
    if report['frames'] == 0:
        raise IhpeError(f'no frames to evaluate (data {args.data!r}, subjects {args.subjects})')
    named = {'baseline': report['baseline'], 'refined': report['refined']}
    extra = {key: report[key] for key in ('frames', 'hand_found', 'stretched_labelled_frames',
                                          'detection', 'detected_stretched_tips', 'median_ms')}
    print(f"hand found in {report['hand_found']} of {report['frames']} frames (the others: no "
          f"estimate, failures in the threshold curve, misses of the detection); "
          f"median {report['median_ms']:.2f} ms per frame")
    if 0 < report['stretched_labelled_frames'] < report['frames']:
        print(f"stretched-finger labels in {report['stretched_labelled_frames']} of "
              f"{report['frames']} frames: the stretched metrics and the detection use those")
    detection = report['detection']
    if detection is not None:
        print(f"stretched-finger detection: precision {detection['precision']:.3f}, "
              f"recall {detection['recall']:.3f}")
    tips = report['detected_stretched_tips']
    if tips:
        hit = tips['true_positive']
        print(f"stretched tips detected and named right: {hit['count']}, refined median "
              f"{hit['refined']['median_mm']:.1f} mm (mean {hit['refined']['mean_mm']:.1f}), "
              f"baseline mean {hit['baseline']['mean_mm']:.1f} mm; missed: "
              f"{tips['missed']['count']} (mean {tips['missed']['mean_mm']:.1f} mm); "
              f"false: {tips['false_positive']}")
    save_outputs(named, result.layout, args, extra=extra)
    return 0
