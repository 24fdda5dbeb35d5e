# Copyright 2026 The ihpe_ros authors. Licensed under the Apache License, Version 2.0.
"""``ihpe-ros convert``: convert joint files between uvd label files, MSRA joint.txt and the
project's result files."""

from __future__ import annotations

import argparse

HELP = 'Convert joint files: uvd label files, MSRA joint.txt / folders, ihpe_ros result files.'

_EPILOG = """\
INPUT is recognised by content, as in "ihpe-ros evaluate": a uvd label file of --format's layout
(with or without names), an ihpe_ros result file, or with --format msra a joint.txt or an MSRA15
folder. OUTPUT is written as --to:
  result       ihpe_ros result file (CSV, mm, camera optical frame; default)
  uvd          uvd label file (u v d per joint, no name column), projected with the intrinsics
  msra-joints  MSRA joint.txt (count line, 21 x y z per line, MSRA's y-up z-negative frame)
uvd files use the intrinsics of the format's published evaluation unless --fx/--fy/--cx/--cy.

examples:
  ihpe-ros convert results/icvl/CVPR18_ICVL_V2V_PoseNet.txt v2v.csv --format icvl
  ihpe-ros convert /data/msra/P8 p8_gt.csv --format msra        # joint.txt + stretched.txt
  ihpe-ros convert tracker_out.csv tracker_out.txt --format icvl --to uvd --layout icvl
"""


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.formatter_class = argparse.RawDescriptionHelpFormatter
    parser.epilog = _EPILOG
    parser.add_argument('input', metavar='INPUT', help='joints file (or MSRA folder)')
    parser.add_argument('output', metavar='OUTPUT', help='file to write')
    parser.add_argument('--format', required=True, choices=('msra', 'icvl', 'nyu'),
                        help='dataset convention of uvd files and MSRA inputs')
    parser.add_argument('--to', default='result', choices=('result', 'uvd', 'msra-joints'),
                        help='output kind (default: result)')
    parser.add_argument('--layout', choices=('msra', 'icvl', 'nyu'),
                        help='map joints to this layout (missing joints become NaN)')
    parser.add_argument('--stretched', metavar='FILE',
                        help='stretched.txt to attach to a result file')
    for axis in ('fx', 'fy', 'cx', 'cy'):
        parser.add_argument(f'--{axis}', type=float, help=f'{axis} (pixels) for uvd files')


def run(args: argparse.Namespace) -> int:
    from pathlib import Path

    import numpy as np

    from ihpe_ros.commands.evaluate import _intrinsics
    from ihpe_ros.datasets import msra
    from ihpe_ros.datasets.results import (
        load_joints_and_names,
        write_result_file,
        write_uvd_labels,
        xyz_to_uvd,
    )
    from ihpe_ros.errors import IhpeError
    from ihpe_ros.joints import MSRA21, convert_joints, layout_by_name

    intrinsics = _intrinsics(args)
    joints, layout, stretched, names = load_joints_and_names(args.input, args.format, intrinsics,
                                                             args.stretched)
    if args.to == 'msra-joints' and args.layout is None:
        args.layout = 'msra'
    if args.layout is not None and args.layout != layout.name:
        target = layout_by_name(args.layout)
        joints = convert_joints(joints, layout, target)
        layout = target
    if args.to == 'result':
        write_result_file(args.output, joints, layout, names=names, stretched=stretched)
    else:
        if np.isnan(joints).any():
            raise IhpeError(f'some {layout.name} joints are missing (NaN) in {args.input}; '
                            f'{args.to} files cannot hold them')
        if args.to == 'uvd':
            # (A uvd name column holds names without spaces; other names are left out.)
            usable = names is not None and all(n and not any(c.isspace() for c in n)
                                               for n in names)
            write_uvd_labels(args.output, xyz_to_uvd(joints, intrinsics),
                             names=names if usable else None)
        else:
            if layout.name != MSRA21.name:
                raise IhpeError('msra-joints needs the msra layout')
            msra.write_msra_joints(args.output, joints)
            if stretched is not None:
                beside = Path(args.output).with_name(msra.STRETCHED_FILE)
                msra.write_stretched(beside, stretched)
                print(f'wrote the stretched-finger flags to {beside}')
    print(f'wrote {len(joints)} frames ({layout.name}, {args.to}) to {args.output}')
    return 0
