# Copyright 2026 The ihpe_ros authors. Licensed under the Apache License, Version 2.0.
"""``ihpe-ros train``: train the models (``baseline`` = the cascaded hierarchical regressor)."""

from __future__ import annotations

import argparse
import itertools
import math
import sys
import time
from typing import Any

from ihpe_ros.commands import (
    add_synthetic_view_arguments,
    fraction,
    nonnegative_int,
    positive_int,
    positive_number,
)

HELP = ('Train a model: "baseline" (cascaded hierarchical regression), "voting" '
        '(neighbour-pixel voting forest), "fingers" (stretched-finger verifier) or "names" '
        '(stretched-finger namer), on synthetic, MSRA15 or ICVL data; "shipped" trains the '
        'whole shipped set.')

_EPILOG = """\
examples:
  ihpe-ros train baseline --format synthetic --subjects 0-7 --test-subject 8 \\
      --frames-per-gesture 20 --out models/
  ihpe-ros train baseline --format msra --data /data/msra --subjects 0-7 --test-subject 8 \\
      --out msra_p8/                    # one fold of the leave-one-subject-out protocol
  ihpe-ros train baseline --format icvl --data /data/icvl/Training \\
      --out icvl_model/                 # Training/labels.txt, images in Training/Depth/
  ihpe-ros train voting --format synthetic --subjects 0-7 --frames-per-gesture 20 --out models/
  ihpe-ros train fingers --format synthetic --subjects 0-7 --frames-per-gesture 14 \\
      --models models/ --out models/      # needs the baseline in --models
  ihpe-ros train names --format synthetic --subjects 0-7 --frames-per-gesture 40 \\
      --models models/ --out models/      # needs the baseline (and verifier) in --models
  ihpe-ros train shipped --out models/   # the four models of the shipped set, in order
"""


#: Most subjects a range of ``--subjects`` may name (MSRA15 has 9, the synthetic engine 9).
MAX_SUBJECT_RANGE = 1000


def parse_subjects(text: str) -> list[str]:
    """``'0-7'`` -> ``['0', ..., '7']``; ``'0,2,5'`` -> ``['0', '2', '5']``; each subject once.

    Raises IhpeError for a range that is not ``LOW-HIGH`` of integers, LOW <= HIGH, at most
    :data:`MAX_SUBJECT_RANGE` subjects.
    """
    from ihpe_ros.errors import IhpeError

    out: list[str] = []
    for part in text.split(','):
        part = part.strip()
        if not part:
            continue
        if '-' in part:
            lo, _, hi = part.partition('-')
            if not (lo.strip().isdecimal() and hi.strip().isdecimal()
                    and 0 <= int(hi) - int(lo) < MAX_SUBJECT_RANGE):
                raise IhpeError(f'--subjects: {part!r} is not a range LOW-HIGH of at most '
                                f'{MAX_SUBJECT_RANGE} subjects (e.g. 0-7)')
            out.extend(str(i) for i in range(int(lo), int(hi) + 1))
        else:
            out.append(part)
    return list(dict.fromkeys(out))


def training_subjects(args: argparse.Namespace) -> list[str]:
    """``--subjects`` without ``--test-subject`` (however either names it: ``8`` or ``P8``)."""
    from ihpe_ros.datasets.msra import msra_subject

    subjects = parse_subjects(args.subjects)
    test = getattr(args, 'test_subject', None)
    if test is None:
        return subjects
    # ('8' and 'P8' name one subject, in MSRA15's folder names as in the engine's ids.)
    return [s for s in subjects if msra_subject(s) != msra_subject(test)]


def _score_threshold(text: str) -> float:
    """A verifier threshold: a finite number >= 0 (above 1: nothing is added by its score)."""
    value = float(text)
    if not (math.isfinite(value) and value >= 0.0):
        raise argparse.ArgumentTypeError(f'expected a finite number >= 0, got {text!r}')
    return value


def parse_gestures(text: str) -> tuple[str, ...]:
    """``'msra'``, ``'all'`` or ``'1,5,click'`` -> gesture names of the synthetic engine."""
    from ihpe_ros.synth.poses import ALL_GESTURES, GESTURES

    names = {'msra': GESTURES, 'all': ALL_GESTURES}.get(text)
    if names is None:
        names = tuple(g for g in text.split(',') if g)
        bad = [g for g in names if g not in ALL_GESTURES]
        if bad or not names:
            raise argparse.ArgumentTypeError(
                f"unknown gestures {bad or text!r}: expected 'msra', 'all' or names from "
                f"{', '.join(ALL_GESTURES)}")
    return tuple(names)


def add_data_arguments(parser: argparse.ArgumentParser) -> None:
    """Options shared by every model kind: where the training frames come from."""
    parser.add_argument('--data', metavar='DIR', help='dataset root (not needed for synthetic)')
    parser.add_argument('--format', default='synthetic', choices=('msra', 'icvl', 'synthetic'),
                        help='dataset format (default: synthetic, rendered on the fly)')
    parser.add_argument('--out', metavar='DIR', required=True, help='output model directory')
    parser.add_argument('--subjects', default='0-7',
                        help='training subjects, e.g. 0-7 or 0,2,5 (synthetic, msra)')
    parser.add_argument('--test-subject', default=None,
                        help='held-out subject evaluated after training (synthetic, msra)')
    parser.add_argument('--frames-per-gesture', type=positive_int, default=10,
                        help='synthetic frames per subject and gesture (default 10)')
    parser.add_argument('--test-frames-per-gesture', type=positive_int, default=5,
                        help='synthetic held-out frames per gesture (default 5)')
    parser.add_argument('--random-poses', type=fraction, default=0.0,
                        help='fraction of synthetic frames with free random poses')
    parser.add_argument('--gestures', default='msra', type=parse_gestures, metavar='LIST',
                        help="synthetic training gestures: 'msra' (the 17 MSRA15 gestures, the "
                             "default), 'all' (those and the gestures node's click and zoom "
                             "poses) or a comma-separated list of names; held-out frames always "
                             "use the 17")
    add_synthetic_view_arguments(parser)
    parser.add_argument('--stride', type=positive_int, default=1,
                        help='use every STRIDE-th real frame (msra, icvl)')
    parser.add_argument('--label-file', default=None,
                        help='ICVL label file (default labels.txt in --data or in the folder '
                             'above it)')
    parser.add_argument('--seed', type=nonnegative_int, default=0, help='random seed (default 0)')
    parser.add_argument('--jobs', type=positive_int, default=1,
                        help='worker processes for rendering and threads for forests')


def add_arguments(parser: argparse.ArgumentParser) -> None:
    kinds = parser.add_subparsers(dest='kind', metavar='KIND', required=True)
    for add_kind in (_add_baseline, _add_voting, _add_fingers, _add_names, _add_shipped):
        add_kind(kinds)


def _add_baseline(kinds: Any) -> None:
    """``train baseline``: the cascade and its forests' settings."""
    base = kinds.add_parser('baseline', help='cascaded hierarchical regression (paper Sec. 2)',
                            description='Train the cascaded hierarchical regressor.',
                            epilog=_EPILOG, formatter_class=argparse.RawDescriptionHelpFormatter)
    add_data_arguments(base)
    base.add_argument('--trees', type=positive_int, default=8, help='trees per forest (default 8)')
    base.add_argument('--max-depth', type=positive_int, default=20, help='tree depth (default 20)')
    base.add_argument('--max-features', type=positive_int, default=200,
                      help='candidate features tried per split (default 200)')
    base.add_argument('--candidates', type=positive_int, default=600,
                      help='random feature bank per forest (default 600)')
    base.add_argument('--finger-candidates', type=positive_int, default=300,
                      help='feature bank per finger forest (default 300)')
    base.add_argument('--update-folds', type=nonnegative_int, default=2,
                      help='out-of-fold training updates between stages (default 2; 0 = off)')
    base.add_argument('--min-samples-leaf', type=positive_int, default=5, help='(default 5)')
    base.add_argument('--n-init', type=positive_int, default=3,
                      help='initialisations per training image (default 3)')
    base.add_argument('--forest', default='extra', choices=('extra', 'random'),
                      help='ExtraTrees (default) or RandomForest')
    base.add_argument('--segmentation', default='auto', choices=('auto', 'segmenter', 'mask'),
                      help='how training frames are segmented (default auto)')
    base.set_defaults(train=_train_baseline)


def _add_voting(kinds: Any) -> None:
    """``train voting``: the per-pixel offset forest."""
    vote = kinds.add_parser('voting', help='neighbour-pixel voting forest (paper Sec. 3.2)',
                            description='Train the per-pixel offset forest of neighbour-pixel '
                                        'voting (Algorithm 2).',
                            epilog=_EPILOG, formatter_class=argparse.RawDescriptionHelpFormatter)
    add_data_arguments(vote)
    vote.add_argument('--trees', type=positive_int, default=8, help='trees (default 8)')
    vote.add_argument('--max-depth', type=positive_int, default=20, help='tree depth (default 20)')
    vote.add_argument('--max-features', type=positive_int, default=200,
                      help='candidate features tried per split (default 200)')
    vote.add_argument('--candidates', type=positive_int, default=400,
                      help='random offset-pair bank (default 400)')
    vote.add_argument('--pixels-per-image', type=positive_int, default=100,
                      help='training pixels sampled per image (default 100)')
    vote.add_argument('--min-samples-leaf', type=positive_int, default=10, help='(default 10)')
    vote.add_argument('--forest', default='extra', choices=('extra', 'random'),
                      help='ExtraTrees (default) or RandomForest')
    vote.set_defaults(train=_train_voting)


def _add_fingers(kinds: Any) -> None:
    """``train fingers``: the stretched-finger verifier."""
    verify = kinds.add_parser('fingers', help='stretched-finger verifier (extension of Sec. 3.1)',
                              description='Train the forest that accepts or rejects the loose '
                                          'stretched-finger candidates (ihpe_ros.finger_verifier)'
                                          '; runs the baseline from --models on every frame.',
                              epilog=_EPILOG,
                              formatter_class=argparse.RawDescriptionHelpFormatter)
    add_data_arguments(verify)
    verify.add_argument('--models', metavar='DIR', default=None,
                        help='folder with the baseline cascade and voting forest (default: the '
                             'shipped models)')
    verify.add_argument('--trees', type=positive_int, default=32, help='trees (default 32)')
    verify.add_argument('--max-depth', type=positive_int, default=14,
                        help='tree depth (default 14)')
    verify.add_argument('--threshold', type=_score_threshold, default=0.5,
                        help='lowest score that adds a candidate the thresholds reject '
                             '(default 0.5)')
    verify.set_defaults(train=_train_fingers)


def _add_names(kinds: Any) -> None:
    """``train names``: the finger namer."""
    names = kinds.add_parser('names', help='stretched-finger namer (extension of Eq. 3)',
                             description='Train the logistic regression that names the detected '
                                         'stretched fingers (ihpe_ros.finger_namer); runs the '
                                         'baseline and verifier from --models on every frame.',
                             epilog=_EPILOG, formatter_class=argparse.RawDescriptionHelpFormatter)
    add_data_arguments(names)
    names.add_argument('--models', metavar='DIR', default=None,
                       help='folder with the baseline cascade, voting forest and verifier '
                            '(default: the shipped models)')
    names.add_argument('--c', type=positive_number, default=1.0,
                       help="inverse L2 regularisation strength, scikit-learn's C (default 1)")
    names.set_defaults(train=_train_names)


def _add_shipped(kinds: Any) -> None:
    """``train shipped``: the whole shipped set."""
    shipped = kinds.add_parser('shipped', help='the whole shipped model set, in one command',
                               description='Train the four models of the shipped set into --out '
                                           '(cascade, voting forest, finger verifier, finger '
                                           'namer), one after the other, with the settings the '
                                           'shipped models were trained with (each step is '
                                           'printed as the single command it runs).')
    shipped.add_argument('--out', metavar='DIR', required=True, help='output model directory')
    shipped.add_argument('--jobs', type=positive_int, default=1,
                         help='worker processes for rendering and threads for forests; the '
                              'models are the same for any value (default 1)')
    shipped.set_defaults(train=_train_shipped)


def _command_of(args) -> str:
    """The manifest's ``command``: the command line the arguments were parsed from (set by
    :func:`ihpe_ros.cli.main`, and per step by ``train shipped``), '' without one."""
    return getattr(args, 'command_line', None) or ''


def _gestures_trained(args) -> list[str] | None:
    """The manifest's record of ``--gestures``: the synthetic gesture names, None for real data."""
    return list(args.gestures) if args.format == 'synthetic' else None


def _counted(frames, total: int, desc: str):
    from ihpe_ros.progress import Progress

    with Progress(total, desc) as bar:
        for frame in frames:
            yield frame
            bar.update(1)


def _frames(args, subjects: list[str], per_gesture: int, seed: int, held_out: bool = False):
    """(iterator of frames, expected count) for ``args.format``; synthetic ``held_out`` frames
    use the 17 MSRA15 gestures whatever ``--gestures`` says (comparable metrics)."""
    from ihpe_ros.errors import IhpeError

    if args.format == 'synthetic':
        from ihpe_ros.synth import generate_camera_mix

        return generate_camera_mix(subjects, per_gesture, seed, cameras=args.cameras,
                                   scene=args.scene, random_poses=args.random_poses,
                                   jobs=args.jobs,
                                   gestures=None if held_out else args.gestures)
    if not args.data:
        raise IhpeError(f'--data DIR is required with --format {args.format}')
    # Real datasets are streamed (only the cascade's hand crops are kept): count unknown.
    if args.format == 'msra':
        from ihpe_ros.datasets.msra import iter_msra
        frames = iter_msra(args.data, subjects=subjects)
    else:
        from ihpe_ros.datasets.icvl import iter_icvl
        frames = iter_icvl(args.data, _label_file(args))
    return itertools.islice(frames, 0, None, args.stride), 0


def _evaluate(model, frames) -> dict:
    import numpy as np

    from ihpe_ros.cascade import segment_from_mask

    preds, masked, truths = [], [], []
    for frame in frames:
        preds.append(model.predict(frame.depth_mm, frame.intrinsics))
        if frame.mask is not None:
            seg = segment_from_mask(frame.depth_mm, frame.intrinsics, frame.mask)
            masked.append(model.predict(frame.depth_mm, frame.intrinsics, segment=seg))
        truths.append(frame.joints_mm)
    truth = np.stack(truths)
    tips = list(model.layout_.fingertips)
    out = {'n_frames': len(truths)}
    for name, pred in (('segmenter', preds), ('gt_mask', masked)):
        if len(pred) != len(truths):
            continue
        err = np.linalg.norm(np.stack(pred) - truth, axis=-1)
        found = np.isfinite(err).all(axis=1)
        out[name] = {'mean_mm': float(err[found].mean()) if found.any() else None,
                     'fingertips_mm': float(err[found][:, tips].mean()) if found.any() else None,
                     'per_joint_mm': [float(v) for v in err[found].mean(axis=0)],
                     'found_fraction': float(found.mean())}
    return out


def _train_baseline(args) -> int:
    from ihpe_ros.cascade import CascadedHandRegressor

    subjects = training_subjects(args)
    frames, total = _frames(args, subjects, args.frames_per_gesture, args.seed)
    model = CascadedHandRegressor(
        n_trees=args.trees, max_depth=args.max_depth, max_features=args.max_features,
        n_candidates=args.candidates, finger_candidates=args.finger_candidates,
        update_folds=args.update_folds, min_samples_leaf=args.min_samples_leaf,
        n_init=args.n_init, forest_kind=args.forest, segmentation=args.segmentation,
        random_state=args.seed, n_jobs=args.jobs)
    t0 = time.perf_counter()
    model.fit(_counted(frames, total, 'frames'),
              progress=lambda msg: print(msg, file=sys.stderr))
    train_s = time.perf_counter() - t0
    metrics = {}
    if args.test_subject is not None:
        test, n_test = _frames(args, [args.test_subject], args.test_frames_per_gesture,
                               args.seed + 1000, held_out=True)
        metrics = _evaluate(model, _counted(test, n_test, 'held-out frames'))
        for key in ('segmenter', 'gt_mask'):
            if key in metrics and metrics[key]['mean_mm'] is not None:
                print(f'held-out subject {args.test_subject} ({key}): mean '
                      f'{metrics[key]["mean_mm"]:.2f} mm, fingertips '
                      f'{metrics[key]["fingertips_mm"]:.2f} mm, found '
                      f'{100 * metrics[key]["found_fraction"]:.0f} %')
    manifest = {
        'command': _command_of(args),
        'training_data': dict(_training_data(args, subjects),
                              n_frames=model.n_training_frames_),
        'held_out': {'subject': args.test_subject, 'metrics': metrics},
        'training_wall_s': train_s,
    }
    npz, _ = model.save(args.out, extra_manifest=manifest)
    print(f'wrote {npz} ({npz.stat().st_size / 1e6:.1f} MB) after {train_s:.0f} s of training')
    return 0


def _train_voting(args) -> int:
    from ihpe_ros.errors import IhpeError
    from ihpe_ros.voting import VotingForest

    subjects = training_subjects(args)
    frames, total = _frames(args, subjects, args.frames_per_gesture, args.seed)
    model = VotingForest(n_trees=args.trees, max_depth=args.max_depth,
                         max_features=args.max_features, min_samples_leaf=args.min_samples_leaf,
                         forest_kind=args.forest, n_candidates=args.candidates,
                         pixels_per_image=args.pixels_per_image, random_state=args.seed,
                         n_jobs=args.jobs)
    t0 = time.perf_counter()
    labelled = (f for f in _counted(frames, total, 'frames') if f.mask is not None
                and f.joints_mm is not None and f.layout.name == 'msra')
    try:
        model.fit(labelled)
    except ValueError as err:
        raise IhpeError(f'cannot train the voting forest: {err}') from err
    train_s = time.perf_counter() - t0
    manifest = {
        'command': _command_of(args),
        'training_data': dict(_training_data(args, subjects),
                              n_frames=model.n_training_frames_,
                              n_samples=model.n_training_samples_),
        # (No held-out check of its own: the subject is only left out of its training.)
        'held_out': {'subject': args.test_subject, 'metrics': None},
        'training_wall_s': train_s,
    }
    npz, _ = model.save(args.out, extra_manifest=manifest)
    print(f'wrote {npz} ({npz.stat().st_size / 1e6:.1f} MB) from {model.n_training_samples_} '
          f'pixels of {model.n_training_frames_} frames after {train_s:.0f} s')
    return 0


def _labelled_frames(args) -> tuple[list[str], Any]:
    """The training subjects (without ``--test-subject``) and their MSRA-labelled frames, with a
    progress bar."""
    subjects = training_subjects(args)
    frames, total = _frames(args, subjects, args.frames_per_gesture, args.seed)
    return subjects, (f for f in _counted(frames, total, 'frames')
                      if f.joints_mm is not None and f.layout.name == 'msra')


def _training_data(args, subjects: list[str]) -> dict:
    """The manifest's ``training_data``: where the frames came from and how they were made.

    The rendering settings (frames per gesture, gestures, scene, cameras, random poses) are
    recorded for synthetic data only, the label file for ICVL, the subjects for synthetic and
    MSRA15 data (ICVL has none), the stride for real data.
    """
    synthetic = args.format == 'synthetic'
    return {'format': args.format, 'data': args.data,
            'subjects': None if args.format == 'icvl' else subjects,
            'frames_per_gesture': args.frames_per_gesture if synthetic else None,
            'gestures': _gestures_trained(args),
            'scene': args.scene if synthetic else None,
            'cameras': args.cameras if synthetic else None,
            'random_poses': args.random_poses if synthetic else None,
            'stride': None if synthetic else args.stride,
            'label_file': _label_file(args), 'seed': args.seed}


def _label_file(args) -> str | None:
    """The ICVL label file read (``--label-file`` or the default one); None for other data."""
    if args.format != 'icvl' or not args.data:
        return None
    from ihpe_ros.datasets.icvl import default_label_file
    return str(args.label_file or default_label_file(args.data))


def _data_description(args, subjects: list[str], n_frames: int, tracker) -> dict:
    """The manifest's ``training_data`` of a model trained on the tracker's own outputs."""
    return dict(_training_data(args, subjects), n_frames=n_frames,
                baseline=str(tracker.model_dir))


def _held_out_check(args, evaluate) -> dict:
    """``evaluate(frames)`` on the ``--test-subject``'s held-out frames, with its ``subject``
    added; empty without a test subject."""
    if args.test_subject is None:
        return {}
    test, n_test = _frames(args, [args.test_subject], args.test_frames_per_gesture,
                           args.seed + 1000, held_out=True)
    result = evaluate(list(_counted(test, n_test, 'held-out frames')))
    result['subject'] = args.test_subject
    return result


def _detection_with_and_without(tracker, verifier, frames) -> dict:
    """Stretched-finger precision/recall of the tracker with ``verifier`` and with thresholds.

    The fingers are named by Eq. 3 in both, so that a namer left in ``--models`` (by an earlier
    run into the same folder) does not move these figures.
    """
    from dataclasses import replace

    import numpy as np

    from ihpe_ros.experiment import detection_scores
    from ihpe_ros.tracker import HandTracker

    truth = np.array([np.asarray(f.stretched, bool) for f in frames]).reshape(-1, 5)
    out = {'n_frames': len(frames)}
    for key, verify in (('verifier', True), ('thresholds', False)):
        variant = HandTracker(cascade=tracker.cascade, voting=tracker.voting, verifier=verifier,
                              config=replace(tracker.config, verify_fingers=verify))
        detected = np.array([variant.track_mm(f.depth_mm.astype(np.float32),
                                              f.intrinsics).stretched for f in frames])
        scores = detection_scores(truth, detected.reshape(-1, 5))
        out[key] = {k: scores[k] for k in ('precision', 'recall', 'tp', 'fp', 'fn')}
    return out


def _train_fingers(args) -> int:
    from ihpe_ros.errors import IhpeError
    from ihpe_ros.finger_verifier import (
        CANDIDATE_PARAMS,
        FEATURE_NAMES,
        train_finger_verifier,
        verifier_samples,
    )
    from ihpe_ros.tracker import HandTracker

    tracker = HandTracker(args.models)
    subjects, labelled = _labelled_frames(args)

    def pipeline(frame):
        return tracker.finger_candidates(frame.depth_mm.astype('float32'), frame.intrinsics,
                                         CANDIDATE_PARAMS)

    t0 = time.perf_counter()
    x, y, n_frames = verifier_samples(labelled, pipeline)
    try:
        verifier = train_finger_verifier(x, y, threshold=args.threshold, n_trees=args.trees,
                                         max_depth=args.max_depth, random_state=args.seed)
    except ValueError as err:
        raise IhpeError(f'cannot train the finger verifier: {err}') from err
    train_s = time.perf_counter() - t0
    held_out = _held_out_check(args, lambda frames: _detection_with_and_without(
        tracker, verifier, frames))
    if held_out:
        for key in ('verifier', 'thresholds'):
            print(f'held-out subject {args.test_subject}, {key}: stretched-finger precision '
                  f'{held_out[key]["precision"]:.3f}, recall {held_out[key]["recall"]:.3f}')
    manifest = {
        'command': _command_of(args),
        'held_out': held_out,
        'training_data': dict(_data_description(args, subjects, n_frames, tracker),
                              n_candidates=int(len(y)),
                              positive_fraction=float(y.mean()) if len(y) else 0.0),
        'forest': {'type': 'scikit-learn RandomForestRegressor on 0/1 labels',
                   'trees': args.trees, 'max_depth': args.max_depth,
                   'min_samples_leaf': 5, 'max_features': 0.5},
        'n_features': len(FEATURE_NAMES),
        'training_wall_s': train_s,
    }
    npz, _ = verifier.save(args.out, extra_manifest=manifest)
    print(f'wrote {npz} ({npz.stat().st_size / 1e3:.0f} kB) from {len(y)} candidates of '
          f'{n_frames} frames ({100 * float(y.mean()):.0f} % positive) after {train_s:.0f} s')
    return 0


def naming_with_and_without(tracker, namer, frames) -> dict:
    """Naming accuracy and stretched-finger precision/recall with ``namer`` and with Eq. 3.

    ``tracker`` detects (:meth:`~ihpe_ros.tracker.HandTracker.detected_fingers`) on each labelled
    frame; naming accuracy is over the detected fingers paired with a true stretched finger
    (:func:`ihpe_ros.finger_namer.match_detections`). Returns ``{'n_frames',
    'matched_detections', 'namer': {...}, 'eq3': {...}}``, each with ``naming_accuracy``,
    ``precision``, ``recall``, ``tp``, ``fp``, ``fn``.
    """
    import numpy as np

    from ihpe_ros.experiment import detection_scores
    from ihpe_ros.finger_namer import match_detections
    from ihpe_ros.fingers import assign_fingers

    truth, named = [], {'namer': [], 'eq3': []}
    correct, matched = {'namer': 0, 'eq3': 0}, 0
    for frame in frames:
        truth.append(np.asarray(frame.stretched, bool))
        out = tracker.detected_fingers(frame.depth_mm.astype('float32'), frame.intrinsics)
        detected, baseline = out if out is not None else ([], None)
        label = match_detections(detected[:5], frame.joints_mm, frame.stretched)
        matched += int(np.sum(label >= 0))
        for key in named:
            names = ({} if not detected else namer.assign(detected, baseline) if key == 'namer'
                     else assign_fingers(detected, baseline))
            flags = np.zeros(5, bool)
            flags[list(names)] = True
            named[key].append(flags)
            index = {id(d): f for f, d in names.items()}
            correct[key] += sum(int(index.get(id(d)) == label[i])
                                for i, d in enumerate(detected[:5]) if label[i] >= 0)
    out = {'n_frames': len(truth), 'matched_detections': matched}
    for key in named:
        scores = detection_scores(np.array(truth).reshape(-1, 5),
                                  np.array(named[key]).reshape(-1, 5))
        out[key] = {k: scores[k] for k in ('precision', 'recall', 'tp', 'fp', 'fn')}
        out[key]['naming_accuracy'] = correct[key] / matched if matched else float('nan')
    return out


def _train_names(args) -> int:
    from ihpe_ros.errors import IhpeError
    from ihpe_ros.finger_namer import NAMING_FEATURES, namer_samples, train_finger_namer
    from ihpe_ros.tracker import HandTracker

    tracker = HandTracker(args.models)
    subjects, labelled = _labelled_frames(args)

    def pipeline(frame):
        return tracker.detected_fingers(frame.depth_mm.astype('float32'), frame.intrinsics)

    t0 = time.perf_counter()
    x, y, n_frames = namer_samples(labelled, pipeline)
    try:
        namer = train_finger_namer(x, y, c=args.c)
    except ValueError as err:
        raise IhpeError(f'cannot train the finger namer: {err}') from err
    train_s = time.perf_counter() - t0
    held_out = _held_out_check(args, lambda frames: naming_with_and_without(
        tracker, namer, frames))
    if held_out:
        for key in ('namer', 'eq3'):
            print(f'held-out subject {args.test_subject}, {key}: naming accuracy '
                  f'{held_out[key]["naming_accuracy"]:.3f}, stretched-finger precision '
                  f'{held_out[key]["precision"]:.3f}, recall {held_out[key]["recall"]:.3f}')
    counts = [int((y == k).sum()) for k in range(5)]
    manifest = {
        'command': _command_of(args),
        'held_out': held_out,
        'training_data': dict(_data_description(args, subjects, n_frames, tracker),
                              n_samples=int(len(y)), samples_per_finger=counts),
        'classifier': {'type': 'scikit-learn LogisticRegression (multinomial, L-BFGS) on '
                               'standardised features', 'C': args.c},
        'n_features': len(NAMING_FEATURES),
        'training_wall_s': train_s,
    }
    npz, _ = namer.save(args.out, extra_manifest=manifest)
    print(f'wrote {npz} ({npz.stat().st_size / 1e3:.1f} kB) from {len(y)} detected fingers of '
          f'{n_frames} frames (index, middle, ring, little, thumb: {counts}) after '
          f'{train_s:.0f} s')
    return 0


#: The shipped model set: (kind, arguments) of each step, in order (the later ones run the
#: earlier ones' models from ``--out``). ``shipped_steps`` adds ``--out``, ``--models`` and
#: ``--jobs``.
SHIPPED_RECIPE = (
    ('baseline', '--format synthetic --subjects 0-7 --test-subject 8 --frames-per-gesture 160 '
                 '--test-frames-per-gesture 4 --scene --cameras both --seed 0'),
    ('voting', '--format synthetic --subjects 0-7 --frames-per-gesture 24 --scene --cameras both '
               '--seed 1'),
    ('fingers', '--format synthetic --subjects 0-7 --test-subject 8 --frames-per-gesture 14 '
                '--test-frames-per-gesture 4 --scene --cameras both --seed 2'),
    ('names', '--format synthetic --subjects 0-7 --test-subject 8 --frames-per-gesture 40 '
              '--test-frames-per-gesture 4 --scene --cameras both --seed 3'),
)


def shipped_steps(out: str, jobs: int = 1) -> list[list[str]]:
    """The ``ihpe-ros train`` argument lists of the shipped set's steps, writing into ``out``."""
    steps = []
    for kind, arguments in SHIPPED_RECIPE:
        argv = [kind, *arguments.split(), '--jobs', str(jobs)]
        if kind in ('fingers', 'names'):
            argv += ['--models', out]
        steps.append(argv + ['--out', out])
    return steps


def _train_shipped(args) -> int:
    import shlex

    parser = argparse.ArgumentParser(prog='ihpe-ros train')
    add_arguments(parser)
    steps = shipped_steps(args.out, args.jobs)
    t0 = time.perf_counter()
    for number, argv in enumerate(steps, 1):
        step = parser.parse_args(argv)
        step.command_line = f'ihpe-ros train {shlex.join(argv)}'
        print(f'[{number}/{len(steps)}] {step.command_line}', flush=True)
        code = int(run(step))
        if code:
            return code
    print(f'trained the shipped set into {args.out} in {time.perf_counter() - t0:.0f} s')
    return 0


def check_test_subject(args: argparse.Namespace) -> None:
    """Refuse a ``--test-subject`` that no held-out check can use, before any training.

    Raises
    ------
    IhpeError
        With ICVL data (its reader has no subjects: the check would score the training
        frames), a synthetic subject the engine does not have, or an MSRA15 subject without
        a folder under ``--data``.
    """
    from ihpe_ros.errors import IhpeError

    subject = getattr(args, 'test_subject', None)
    if subject is None:
        return
    if args.format == 'icvl':
        raise IhpeError('--test-subject is for synthetic and msra data: ICVL frames have no '
                        'subjects (score held-out ICVL frames with ihpe-ros evaluate '
                        '--format icvl after training)')
    if args.format == 'synthetic':
        from ihpe_ros.synth.hand import subject_shape
        try:
            subject_shape(subject)
        except ValueError as err:
            raise IhpeError(f'--test-subject: {err}') from None
        return
    from pathlib import Path

    from ihpe_ros.datasets.msra import msra_subject
    if args.data and not (Path(args.data) / msra_subject(subject)).is_dir():
        raise IhpeError(f'--test-subject {subject}: {Path(args.data) / msra_subject(subject)} '
                        f'does not exist')


def run(args: argparse.Namespace) -> int:
    from ihpe_ros.errors import IhpeError

    if getattr(args, 'kind', None) in ('voting', 'fingers', 'names') and args.format == 'icvl':
        raise IhpeError(f'train {args.kind} needs MSRA-layout joints (21, as the refinement '
                        'uses them); ICVL has 16: train it on synthetic or MSRA15 data')
    check_test_subject(args)
    return int(args.train(args))
