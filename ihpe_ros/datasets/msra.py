# Copyright 2026 The ihpe_ros authors. Licensed under the Apache License, Version 2.0.
"""MSRA15 (cvpr15_MSRAHandGestureDB): reader and writer.

Layout: ``P{0..8}/{1,...,9,I,IP,L,MP,RP,T,TIP,Y}/NNNNNN_depth.bin`` plus one ``joint.txt`` per
folder. A ``.bin`` file is 6 little-endian 32-bit integers (image width, height, left, top, right,
bottom; the box is ``[left, right) x [top, bottom)``) then ``(right-left)*(bottom-top)`` float32
depths in mm, row-major. ``joint.txt`` is the frame count, then 21 x (x y z) mm per line in MSRA's
camera frame (y up, z negative, i.e. looking down -z). The reader converts joints to the optical
frame, ``(x, -y, -z)``; the writer converts back.

This project adds ``stretched.txt`` beside ``joint.txt`` (the paper's stretched-out labels): the
frame count, then one line per frame of five 0/1 flags (index, middle, ring, little, thumb).
"""

from __future__ import annotations

import logging
from collections.abc import Iterable, Iterator
from pathlib import Path

import numpy as np

from ihpe_ros.camera import MSRA_INTRINSICS, Intrinsics
from ihpe_ros.datasets.missing import MissingFiles
from ihpe_ros.errors import DatasetFormatError
from ihpe_ros.frames import LabelledFrame, check_dataset_camera
from ihpe_ros.joints import MSRA21, NUM_FINGERS, NUM_JOINTS

__all__ = [
    'GESTURES',
    'JOINT_FILE',
    'MSRA_INTRINSICS',
    'MsraWriter',
    'STRETCHED_FILE',
    'iter_msra',
    'msra_subject',
    'read_msra_bin',
    'read_msra_joints',
    'read_msra_labels',
    'read_stretched',
    'write_msra_bin',
    'write_msra_joints',
    'write_stretched',
]

_LOG = logging.getLogger(__name__)

#: MSRA15's 17 gesture folders, in the dataset's order.
GESTURES = ('1', '2', '3', '4', '5', '6', '7', '8', '9',
            'I', 'IP', 'L', 'MP', 'RP', 'T', 'TIP', 'Y')
JOINT_FILE = 'joint.txt'
STRETCHED_FILE = 'stretched.txt'
_HEADER = np.dtype('<i4')
_DEPTH = np.dtype('<f4')
_FLIP = np.array([1.0, -1.0, -1.0], dtype=np.float32)



#: Largest image side the reader accepts and the writer writes, pixels (the node's limit too: a
#: 24-byte header cannot make the reader allocate more).
MAX_SIDE = 4096

def msra_subject(subject: str | int) -> str:
    """Folder name of a subject: ``'3'``, ``3`` and ``'P3'`` all give ``'P3'``."""
    text = str(subject).strip()
    if text[:1] in ('P', 'p'):
        text = text[1:]
    if not text.isdigit():
        raise DatasetFormatError(f'MSRA subject must be a number or P<number>, got {subject!r}')
    return f'P{int(text)}'


# --------------------------------------------------------------------------- .bin depth files

def read_msra_bin(path: str | Path) -> tuple[np.ndarray, tuple[int, int, int, int]]:
    """Read one MSRA ``.bin`` depth file.

    Returns
    -------
    depth_mm : ndarray of shape (height, width), float32
        Full image, mm; zero outside the stored box.
    box : tuple of int
        ``(left, top, right, bottom)``, right/bottom exclusive.
    """
    path = Path(path)
    try:
        data = path.read_bytes()
    except OSError as err:
        raise DatasetFormatError(f'cannot read MSRA depth file {path}: {err.strerror}') from err
    if len(data) < 24:
        raise DatasetFormatError(f'{path}: expected a 24-byte header, file has {len(data)} bytes')
    width, height, left, top, right, bottom = (int(v) for v in np.frombuffer(data, _HEADER, 6))
    if not (0 < width <= MAX_SIDE and 0 < height <= MAX_SIDE and 0 <= left <= right <= width
            and 0 <= top <= bottom <= height):
        raise DatasetFormatError(
            f'{path}: bad header width, height, left, top, right, bottom = '
            f'{(width, height, left, top, right, bottom)!r}')
    box_w, box_h = right - left, bottom - top
    expected = 24 + 4 * box_w * box_h
    if len(data) != expected:
        raise DatasetFormatError(f'{path}: box {box_w}x{box_h} needs {expected} bytes, file has '
                                 f'{len(data)}')
    depth = np.zeros((height, width), dtype=np.float32)
    depth[top:bottom, left:right] = np.frombuffer(data, _DEPTH, box_w * box_h, 24).reshape(
        box_h, box_w)
    return depth, (left, top, right, bottom)


def write_msra_bin(path: str | Path, depth_mm: np.ndarray, mask: np.ndarray | None = None
                   ) -> tuple[int, int, int, int]:
    """Write one MSRA ``.bin`` depth file, storing the tight box of the hand.

    Parameters
    ----------
    depth_mm : ndarray of shape (H, W)
        Depth, mm, 0 = invalid.
    mask : ndarray of shape (H, W), bool, optional
        Hand mask; when given the box is the mask's and depth outside the mask is stored as 0.

    Returns
    -------
    tuple of int
        The stored box ``(left, top, right, bottom)``.
    """
    depth = np.asarray(depth_mm, dtype=np.float32)
    if depth.ndim != 2 or not (0 < depth.shape[0] <= MAX_SIDE and 0 < depth.shape[1] <= MAX_SIDE):
        raise ValueError(f'depth_mm must be 2-D with sides from 1 to {MAX_SIDE} pixels (what '
                         f'read_msra_bin reads back), got shape {depth.shape}')
    keep = depth != 0 if mask is None else np.asarray(mask, dtype=bool)
    if keep.shape != depth.shape:
        raise ValueError(f'mask shape {keep.shape} differs from depth shape {depth.shape}')
    if mask is not None:
        depth = np.where(keep, depth, np.float32(0))
    rows, cols = np.flatnonzero(keep.any(axis=1)), np.flatnonzero(keep.any(axis=0))
    if rows.size == 0:
        left = top = right = bottom = 0
    else:
        top, bottom, left, right = int(rows[0]), int(rows[-1]) + 1, int(cols[0]), int(cols[-1]) + 1
    height, width = depth.shape
    header = np.array([width, height, left, top, right, bottom], dtype=_HEADER)
    box = np.ascontiguousarray(depth[top:bottom, left:right], dtype=_DEPTH)
    with open(path, 'wb') as handle:
        handle.write(header.tobytes())
        handle.write(box.tobytes())
    return left, top, right, bottom


# --------------------------------------------------------------------------- label files

def read_msra_joints(path: str | Path) -> np.ndarray:
    """Read an MSRA ``joint.txt`` and convert it to the optical frame.

    Returns
    -------
    ndarray of shape (N, 21, 3), float32
        Joints, mm, camera optical frame (x right, y down, z forward).
    """
    path = Path(path)
    try:
        lines = path.read_text(encoding='utf-8').split('\n')
    except OSError as err:
        raise DatasetFormatError(f'cannot read MSRA joint file {path}: {err.strerror}') from err
    except UnicodeDecodeError as err:
        raise DatasetFormatError(f'{path}: not a text file: {err}') from err
    try:
        count = int(lines[0].strip())
    except ValueError:
        raise DatasetFormatError(f'{path}: first line should be the frame count, found '
                                 f'{lines[0][:40]!r}') from None
    body = [line for line in lines[1:] if line.strip()]
    if len(body) != count:
        raise DatasetFormatError(f'{path}: header says {count} frames, found {len(body)} lines')
    try:
        values = np.array([[float(v) for v in line.split()] for line in body], dtype=np.float64)
    except ValueError as err:
        raise DatasetFormatError(f'{path}: {err}') from err
    if count and values.shape != (count, 3 * NUM_JOINTS):
        raise DatasetFormatError(f'{path}: expected {3 * NUM_JOINTS} numbers per line')
    fits = (np.abs(values) <= np.finfo(np.float32).max).all(axis=1) if count else []
    if not np.all(fits):              # (NaN, inf, or beyond float32)
        raise DatasetFormatError(f'{path}:{int(np.flatnonzero(~fits)[0]) + 2}: a coordinate '
                                 'is not a finite number (or beyond float32)')
    return values.astype(np.float32).reshape(count, NUM_JOINTS, 3) * _FLIP


def write_msra_joints(path: str | Path, joints_mm: np.ndarray) -> None:
    """Write an MSRA ``joint.txt`` from optical-frame joints.

    Parameters
    ----------
    joints_mm : ndarray of shape (N, 21, 3)
        Joints, mm, camera optical frame; written as (x, -y, -z) like the dataset.
    """
    joints = np.asarray(joints_mm, dtype=np.float32).reshape(-1, NUM_JOINTS, 3) * _FLIP
    with open(path, 'w', encoding='utf-8') as handle:
        handle.write(f'{len(joints)}\n')
        for row in joints.reshape(len(joints), -1):
            handle.write(' '.join(str(v) for v in row) + '\n')


def read_stretched(path: str | Path) -> np.ndarray:
    """Read a ``stretched.txt``: count line, then five 0/1 flags per frame.

    Returns
    -------
    ndarray of shape (N, 5), bool
        Finger order index, middle, ring, little, thumb.
    """
    path = Path(path)
    try:
        lines = [line.split() for line in path.read_text(encoding='utf-8').splitlines()]
    except OSError as err:
        raise DatasetFormatError(f'cannot read stretched file {path}: {err.strerror}') from err
    except UnicodeDecodeError as err:
        raise DatasetFormatError(f'{path}: not a text file: {err}') from err
    lines = [tokens for tokens in lines if tokens]
    if not lines or len(lines[0]) != 1 or not (lines[0][0].isascii()
                                               and lines[0][0].isdigit()):
        raise DatasetFormatError(f'{path}: first line should be the frame count')
    count = int(lines[0][0])
    body = lines[1:]
    if len(body) != count or any(len(t) != NUM_FINGERS or set(t) - {'0', '1'} for t in body):
        raise DatasetFormatError(f'{path}: expected {count} lines of five 0/1 flags')
    return np.array([[t == '1' for t in tokens] for tokens in body], dtype=bool).reshape(
        count, NUM_FINGERS)


def write_stretched(path: str | Path, stretched: np.ndarray) -> None:
    """Write a ``stretched.txt`` from ``(N, 5)`` bool flags."""
    flags = np.asarray(stretched, dtype=bool).reshape(-1, NUM_FINGERS)
    with open(path, 'w', encoding='utf-8') as handle:
        handle.write(f'{len(flags)}\n')
        for row in flags:
            handle.write(' '.join('1' if f else '0' for f in row) + '\n')


# --------------------------------------------------------------------------- dataset walking

def _gesture_order(name: str) -> tuple[int, str]:
    return (GESTURES.index(name) if name in GESTURES else len(GESTURES), name)


def _folders(root: Path, subjects: Iterable[str | int] | None,
             gestures: Iterable[str] | None) -> Iterator[tuple[str, str, Path]]:
    if not root.is_dir():
        raise DatasetFormatError(f'MSRA15 root {root} is not a folder')
    if subjects is None:
        names = sorted((p.name for p in root.iterdir() if p.is_dir() and p.name[:1] == 'P'
                        and p.name[1:].isdigit()), key=lambda n: int(n[1:]))
    else:
        names = list(dict.fromkeys(msra_subject(s) for s in subjects))   # ('8' and 'P8': once)
    if not names:
        raise DatasetFormatError(f'no subject folders P0, P1, ... under {root}')
    wanted = None if gestures is None else [str(g) for g in gestures]
    for subject in names:
        subject_dir = root / subject
        if not subject_dir.is_dir():
            raise DatasetFormatError(f'subject folder {subject_dir} does not exist')
        if wanted is None:
            folders = sorted((p.name for p in subject_dir.iterdir()
                              if (p / JOINT_FILE).is_file()), key=_gesture_order)
        else:
            folders = wanted
        for gesture in folders:
            folder = subject_dir / gesture
            if not (folder / JOINT_FILE).is_file():
                raise DatasetFormatError(f'{folder} has no {JOINT_FILE}')
            yield subject, gesture, folder


def _folder_labels(folder: Path) -> tuple[np.ndarray, np.ndarray | None]:
    joints = read_msra_joints(folder / JOINT_FILE)
    stretched = None
    if (folder / STRETCHED_FILE).is_file():
        stretched = read_stretched(folder / STRETCHED_FILE)
        if len(stretched) != len(joints):
            raise DatasetFormatError(f'{folder}: {STRETCHED_FILE} has {len(stretched)} frames, '
                                     f'{JOINT_FILE} has {len(joints)}')
    return joints, stretched


def read_msra_labels(root: str | Path, subjects: Iterable[str | int] | None = None,
                     gestures: Iterable[str] | None = None, all_or_none: bool = False
                     ) -> tuple[np.ndarray, np.ndarray | None]:
    """Read only the labels of an MSRA15 tree, in :func:`iter_msra` order (no depth files).

    Parameters
    ----------
    root, subjects, gestures
        As :func:`iter_msra` takes them.
    all_or_none : bool
        Raise DatasetFormatError when some gesture folders have a ``stretched.txt`` and others
        not (instead of returning no flags).

    Returns
    -------
    joints_mm : ndarray of shape (N, 21, 3), float32
        mm, camera optical frame.
    stretched : ndarray of shape (N, 5), bool, or None
        None unless every folder has a ``stretched.txt``.
    """
    all_joints, all_flags = [], []
    for _, _, folder in _folders(Path(root), subjects, gestures):
        joints, flags = _folder_labels(folder)
        all_joints.append(joints)
        all_flags.append(flags)
    joints = np.concatenate(all_joints) if all_joints else np.zeros((0, NUM_JOINTS, 3),
                                                                    np.float32)
    labelled = sum(f is not None for f in all_flags)
    if all_flags and labelled == len(all_flags):
        return joints, np.concatenate(all_flags)
    if all_or_none and labelled:
        raise DatasetFormatError(f'{root}: {STRETCHED_FILE} in {labelled} of {len(all_flags)} '
                                 'gesture folders; give it in all of them, or none')
    return joints, None


def iter_msra(root: str | Path, subjects: Iterable[str | int] | None = None,
              gestures: Iterable[str] | None = None,
              intrinsics: Intrinsics = MSRA_INTRINSICS) -> Iterator[LabelledFrame]:
    """Stream the frames of an MSRA15 tree, one folder's labels in memory at a time.

    Parameters
    ----------
    root : str or Path
        Folder holding ``P0`` ... ``P8``.
    subjects : iterable of str or int, optional
        e.g. ``['P8']`` or ``[8]``; default every ``P<n>`` folder, in numeric order.
    gestures : iterable of str, optional
        Gesture folder names; default every folder with a ``joint.txt``, in MSRA's order.
    intrinsics : Intrinsics
        Camera of the frames (MSRA15's: f = 241.42, centre (160, 120)).

    Yields
    ------
    LabelledFrame
        ``depth_mm`` (H, W) float32 mm, zero outside the stored box; ``mask`` (H, W) bool, its
        valid pixels (MSRA15 stores the segmented hand); ``joints_mm`` (21, 3) float32 mm,
        optical frame; ``stretched`` (5,) bool or None; ``subject`` ``'P0'`` ...;
        ``gesture``; ``name`` like ``'P0/1/000000_depth.bin'``.
    """
    root = Path(root)
    # (Labelled but absent, as in a partial copy: skipped, as the public loaders do.)
    missing = MissingFiles(_LOG, 'labelled in joint.txt but not found')
    found = 0
    for subject, gesture, folder in _folders(root, subjects, gestures):
        joints, stretched = _folder_labels(folder)
        for index in range(len(joints)):
            path = folder / f'{index:06d}_depth.bin'
            if not path.is_file():
                missing.add(path)
                continue
            depth, _ = read_msra_bin(path)
            found += 1
            if depth.shape != (intrinsics.height, intrinsics.width):
                raise DatasetFormatError(
                    f'{path}: image is {depth.shape[1]}x{depth.shape[0]}, the intrinsics are for '
                    f'{intrinsics.width}x{intrinsics.height}; pass matching intrinsics')
            # (MSRA15's files hold the segmented hand: its valid pixels are its mask.)
            yield LabelledFrame(
                depth_mm=depth, intrinsics=intrinsics, joints_mm=joints[index].copy(),
                layout=MSRA21, mask=depth > 0,
                stretched=None if stretched is None else stretched[index].copy(),
                subject=subject, gesture=gesture, name=f'{subject}/{gesture}/{path.name}')
    missing.finish(found > 0,
                   lambda n: f'none of the {n} frames labelled under {root} has its .bin file',
                   lambda n: f'{n} labelled MSRA15 frames were not found and were skipped')


class MsraWriter:
    """Write frames as an MSRA15 tree (a context manager).

    Each :meth:`write` stores ``P{subject}/{gesture}/NNNNNN_depth.bin`` (numbered per folder from
    0); :meth:`close` writes each folder's ``joint.txt`` and, where frames carry stretched flags,
    ``stretched.txt``. Writing into a folder that already holds ``.bin`` files is refused.

    Parameters
    ----------
    root : str or Path
        Output folder (created if needed).
    """

    def __init__(self, root: str | Path):
        self.root = Path(root)
        self._joints: dict[Path, list[np.ndarray]] = {}
        self._flags: dict[Path, list[np.ndarray | None]] = {}

    def __enter__(self) -> MsraWriter:
        return self

    def __exit__(self, exc_type, exc, tb) -> None:
        self.close()

    def write(self, frame: LabelledFrame) -> Path:
        """Store one frame; returns the ``.bin`` path written.

        ``frame.subject`` (``'3'`` or ``'P3'``; empty means ``'P0'``) and ``frame.gesture``
        choose the folder; the frame needs MSRA21 joints. With ``frame.mask`` the box is the
        mask's (depth outside it is stored as 0), else the box of the nonzero depth.
        """
        if frame.joints_mm is None or frame.layout.name != MSRA21.name:
            raise DatasetFormatError(f'MsraWriter needs MSRA21 joints, frame {frame.name!r} has '
                                     f'{"none" if frame.joints_mm is None else frame.layout.name}')
        if not frame.gesture or '/' in frame.gesture:
            raise DatasetFormatError(f'frame {frame.name!r}: gesture {frame.gesture!r} is not a '
                                     'folder name; set LabelledFrame.gesture')
        check_dataset_camera(frame, MSRA_INTRINSICS, 'MSRA15')
        folder = self.root / msra_subject(frame.subject or '0') / frame.gesture
        if folder not in self._joints:
            if folder.is_dir() and any(folder.glob('*_depth.bin')):
                raise DatasetFormatError(f'{folder} already holds .bin files; write into an '
                                         'empty folder')
            folder.mkdir(parents=True, exist_ok=True)
            self._joints[folder], self._flags[folder] = [], []
        flags = self._flags[folder]
        has = frame.stretched is not None
        if flags and (flags[0] is not None) != has:
            raise DatasetFormatError(f'{folder}: some frames have stretched flags and some not')
        index = len(self._joints[folder])
        path = folder / f'{index:06d}_depth.bin'
        write_msra_bin(path, frame.depth_mm, frame.mask)
        self._joints[folder].append(np.asarray(frame.joints_mm, np.float32).reshape(NUM_JOINTS, 3))
        flags.append(np.asarray(frame.stretched, bool).reshape(NUM_FINGERS) if has else None)
        return path

    def close(self) -> None:
        """Write the label files of every folder written to."""
        for folder, joints in self._joints.items():
            if not joints:     # (its first frame failed: nothing to label)
                continue
            write_msra_joints(folder / JOINT_FILE, np.stack(joints))
            flags = self._flags[folder]
            if flags and flags[0] is not None:
                write_stretched(folder / STRETCHED_FILE, np.stack(flags))
        self._joints.clear()
        self._flags.clear()
