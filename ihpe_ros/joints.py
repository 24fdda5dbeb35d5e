# Copyright 2026 The ihpe_ros authors. Licensed under the Apache License, Version 2.0.
"""Joint layouts: the canonical 21-joint MSRA15 order, ICVL's 16, NYU's 14, and maps between them.

The canonical layout (used by every array called ``joints`` in this package) is MSRA15's::

    0 wrist
    1-4   index  MCP, PIP, DIP, TIP
    5-8   middle MCP, PIP, DIP, TIP
    9-12  ring   MCP, PIP, DIP, TIP
    13-16 little MCP, PIP, DIP, TIP
    17-20 thumb  MCP, PIP, DIP, TIP   (MSRA's names; anatomically CMC/MCP, MCP/IP, IP, tip)

Finger order everywhere: index, middle, ring, little, thumb.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

__all__ = [
    'FINGER_NAMES',
    'FINGER_JOINTS',
    'FINGERTIPS',
    'FINGER_ROOTS',
    'ICVL16',
    'JointLayout',
    'MSRA21',
    'NYU14',
    'NUM_FINGERS',
    'NUM_JOINTS',
    'PALM_JOINTS',
    'WRIST',
    'convert_joints',
    'layout_by_name',
]

FINGER_NAMES = ('index', 'middle', 'ring', 'little', 'thumb')
NUM_FINGERS = 5
NUM_JOINTS = 21
WRIST = 0
#: (5, 4) int: the canonical joint indices of each finger, root (MCP) to tip.
FINGER_JOINTS = np.arange(1, NUM_JOINTS, dtype=np.intp).reshape(NUM_FINGERS, 4)
#: (5,) int: fingertip indices 4, 8, 12, 16, 20.
FINGERTIPS = FINGER_JOINTS[:, 3].copy()
#: (5,) int: finger root (MCP) indices 1, 5, 9, 13, 17.
FINGER_ROOTS = FINGER_JOINTS[:, 0].copy()
#: (6,) int: the palm joints regressed by the palm stages: wrist + the five roots.
PALM_JOINTS = np.concatenate([[WRIST], FINGER_ROOTS]).astype(np.intp)
# Shared tables: read-only, so that no caller can change them for every other.
for _table in (FINGER_JOINTS, FINGERTIPS, FINGER_ROOTS, PALM_JOINTS):
    _table.flags.writeable = False
del _table


@dataclass(frozen=True)
class JointLayout:
    """A dataset's joint order.

    Attributes
    ----------
    name : str
        Short name, e.g. ``'msra'``.
    joint_names : tuple of str
        One name per joint, in the layout's order.
    fingertips : tuple of int
        Indices of the fingertips, in finger order index, middle, ring, little, thumb.
    finger_joints : tuple of tuple of int
        For each finger (index … thumb), its joint indices from root to tip.
    to_msra : tuple of int
        For each joint of this layout, the canonical MSRA joint it corresponds to, or -1.
    """

    name: str
    joint_names: tuple[str, ...]
    fingertips: tuple[int, ...]
    finger_joints: tuple[tuple[int, ...], ...]
    to_msra: tuple[int, ...]

    @property
    def num_joints(self) -> int:
        return len(self.joint_names)

    @property
    def palm_joints(self) -> tuple[int, ...]:
        """Joints regressed by the palm stages: every joint outside the fingers, then each root."""
        in_fingers = {j for finger in self.finger_joints for j in finger}
        others = tuple(j for j in range(self.num_joints) if j not in in_fingers)
        return others + tuple(finger[0] for finger in self.finger_joints)


_MSRA_NAMES = ('wrist',) + tuple(
    f'{finger}_{part}' for finger in FINGER_NAMES for part in ('mcp', 'pip', 'dip', 'tip'))

MSRA21 = JointLayout(
    name='msra',
    joint_names=_MSRA_NAMES,
    fingertips=tuple(int(i) for i in FINGERTIPS),
    finger_joints=tuple(tuple(int(i) for i in row) for row in FINGER_JOINTS),
    to_msra=tuple(range(NUM_JOINTS)),
)

# ICVL: 0 palm; thumb, index, middle, ring, pinky each root, mid, tip.
ICVL16 = JointLayout(
    name='icvl',
    joint_names=('palm',
                 'thumb_root', 'thumb_mid', 'thumb_tip',
                 'index_root', 'index_mid', 'index_tip',
                 'middle_root', 'middle_mid', 'middle_tip',
                 'ring_root', 'ring_mid', 'ring_tip',
                 'little_root', 'little_mid', 'little_tip'),
    fingertips=(6, 9, 12, 15, 3),
    finger_joints=((4, 5, 6), (7, 8, 9), (10, 11, 12), (13, 14, 15), (1, 2, 3)),
    # Palm centre has no MSRA twin; roots map to MCPs, mids to PIPs, tips to tips.
    to_msra=(-1, 17, 18, 20, 1, 2, 4, 5, 6, 8, 9, 10, 12, 13, 14, 16),
)

# NYU evaluation subset: 0 pinky tip, 1 pinky root, 2 ring tip, 3 ring root, 4 middle tip,
# 5 middle root, 6 index tip, 7 index root, 8 thumb tip, 9 thumb root 2, 10 thumb root 1,
# 11 wrist 2, 12 wrist 1, 13 palm.
NYU14 = JointLayout(
    name='nyu',
    joint_names=('little_tip', 'little_root', 'ring_tip', 'ring_root', 'middle_tip',
                 'middle_root', 'index_tip', 'index_root', 'thumb_tip', 'thumb_root2',
                 'thumb_root1', 'wrist2', 'wrist1', 'palm'),
    fingertips=(6, 4, 2, 0, 8),
    finger_joints=((7, 6), (5, 4), (3, 2), (1, 0), (10, 9, 8)),
    to_msra=(16, 13, 12, 9, 8, 5, 4, 1, 20, 18, 17, -1, 0, -1),
)

_LAYOUTS = {layout.name: layout for layout in (MSRA21, ICVL16, NYU14)}


def layout_by_name(name: str) -> JointLayout:
    """Return the layout called ``name`` (``'msra'``, ``'icvl'`` or ``'nyu'``)."""
    try:
        return _LAYOUTS[name]
    except KeyError:
        raise ValueError(f'unknown joint layout {name!r}; '
                         f'expected one of {sorted(_LAYOUTS)}') from None


def convert_joints(joints: np.ndarray, source: JointLayout, target: JointLayout) -> np.ndarray:
    """Map joints between layouts where joints correspond.

    Parameters
    ----------
    joints : ndarray of shape (..., source.num_joints, D)
        Joint coordinates in the source layout (any unit, any D).
    source, target : JointLayout

    Returns
    -------
    ndarray of shape (..., target.num_joints, D), float64
        Joints in the target layout; joints with no counterpart in the source are NaN.
    """
    joints = np.asarray(joints, dtype=np.float64)
    if joints.shape[-2] != source.num_joints:
        raise ValueError(f'expected {source.num_joints} {source.name} joints, '
                         f'got shape {joints.shape}')
    msra_index_of_source = {m: i for i, m in enumerate(source.to_msra) if m >= 0}
    out = np.full(joints.shape[:-2] + (target.num_joints, joints.shape[-1]), np.nan)
    for t_index, msra_index in enumerate(target.to_msra):
        s_index = msra_index_of_source.get(msra_index)
        if s_index is not None:
            out[..., t_index, :] = joints[..., s_index, :]
    return out
