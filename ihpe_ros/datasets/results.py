# Copyright 2026 The ihpe_ros authors. Licensed under the Apache License, Version 2.0.
"""Joint files: uvd label files, the project's own result files, and one loader for evaluation.

uvd label files (ICVL, NYU, the published results of other methods) hold one frame per line,
``[name] u1 v1 d1 ... uJ vJ dJ``: pixel column, pixel row, depth in mm, with or without a leading
name column.

The project's result file (``.csv``) is plain text::

    # ihpe_ros joints v1
    # layout: msra
    # units: mm, camera optical frame (x right, y down, z forward)
    name,wrist_x,wrist_y,wrist_z,...,thumb_tip_z[,stretched_index,...,stretched_thumb]
    P0/1/000000_depth.bin,12.5,-3.25,351.0,...[,1,0,0,0,1]

one line per frame, joints in the named layout's order, ``nan`` for a joint the source lacks;
the five ``stretched_*`` columns (0/1, finger order index, middle, ring, little, thumb) are
optional.
"""

from __future__ import annotations

import io
import math
from collections.abc import Iterator
from pathlib import Path

import numpy as np

from ihpe_ros.camera import ICVL_INTRINSICS, MSRA_INTRINSICS, NYU_INTRINSICS, Intrinsics
from ihpe_ros.errors import DatasetFormatError
from ihpe_ros.joints import FINGER_NAMES, NUM_FINGERS, JointLayout, layout_by_name

__all__ = [
    'EVALUATION_INTRINSICS',
    'RESULT_MAGIC',
    'ResultFileWriter',
    'iter_uvd_labels',
    'load_joints_and_names',
    'load_joints_file',
    'read_result_file',
    'read_uvd_labels',
    'read_uvd_labels_with_names',
    'uvd_to_xyz',
    'write_result_file',
    'write_uvd_labels',
    'xyz_to_uvd',
]

#: First line of every project result file.
RESULT_MAGIC = '# ihpe_ros joints v1'
#: Largest coordinate magnitude the readers take, mm (beyond it errors would overflow).
_FLOAT32_MAX = float(np.finfo(np.float32).max)
_STRETCHED_COLUMNS = tuple(f'stretched_{name}' for name in FINGER_NAMES)

#: Intrinsics that the published evaluation of each dataset's uvd files uses (see
#: ``shared/real/published_results/SOURCE.txt``). NYU's published evaluation uses fy = -587.07
#: (y up); we use +587.07 so that joints come out in the optical frame (y down): the 3D error is
#: the same because ground truth and prediction are flipped alike.
EVALUATION_INTRINSICS = {
    'icvl': ICVL_INTRINSICS,
    'nyu': NYU_INTRINSICS,
    'msra': MSRA_INTRINSICS,
}


def uvd_to_xyz(uvd: np.ndarray, intrinsics: Intrinsics) -> np.ndarray:
    """Back-project ``(..., 3)`` u, v (pixels), d (mm) to camera-frame xyz, float64, mm."""
    return intrinsics.unproject(uvd)


def xyz_to_uvd(joints_mm: np.ndarray, intrinsics: Intrinsics) -> np.ndarray:
    """Project ``(..., 3)`` camera-frame xyz (mm) to u, v (pixels), d (mm), float64."""
    return intrinsics.project(joints_mm)


def _parse_uvd_line(tokens: list[str], num_joints: int, path: Path, line_no: int):
    n = 3 * num_joints
    if len(tokens) == n + 1:
        name, numbers = tokens[0], tokens[1:]
        if _is_number(name):
            # (A name-less line with one number too many would otherwise be read shifted by one.)
            raise DatasetFormatError(f'{path}:{line_no}: {n + 1} numbers, expected {n} '
                                     f'({num_joints} joints x u v d), optionally after a name')
    elif len(tokens) == n:
        name, numbers = None, tokens
    else:
        raise DatasetFormatError(
            f'{path}:{line_no}: expected {n} numbers ({num_joints} joints x u v d), optionally '
            f'after a name, found {len(tokens)} fields')
    try:
        if any('_' in t for t in numbers):      # (Python's float reads '1_0' as 10)
            raise ValueError('a number with "_" in it')
        values = np.array([float(t) for t in numbers], dtype=np.float64)
    except ValueError as err:
        raise DatasetFormatError(f'{path}:{line_no}: not a number: {err}') from err
    if not (np.abs(values) <= _FLOAT32_MAX).all():
        raise DatasetFormatError(f'{path}:{line_no}: a coordinate is not a finite number within '
                                 'float32 (label files have no missing value)')
    return name, values.reshape(num_joints, 3)


def _is_number(token: str) -> bool:
    """Whether ``token`` reads as a float."""
    try:
        float(token)
    except ValueError:
        return False
    return True


def iter_uvd_labels(path: str | Path, num_joints: int) -> Iterator[tuple[str | None, np.ndarray]]:
    """Stream a uvd label file, one frame at a time.

    Parameters
    ----------
    path : str or Path
        Label file: lines ``[name] u1 v1 d1 ... uJ vJ dJ``; blank lines are skipped.
    num_joints : int
        J, the number of joints per line.

    Yields
    ------
    name : str or None
        The line's name column, None when the file has none.
    uvd : ndarray of shape (J, 3), float64
        Pixel column, pixel row, depth in mm.
    """
    path = Path(path)
    try:
        handle = open(path, encoding='utf-8')
    except OSError as err:
        raise DatasetFormatError(f'cannot open label file {path}: {err.strerror}') from err
    with handle:
        line_no = 0
        try:
            for line_no, line in enumerate(handle, start=1):
                tokens = line.split()
                if tokens:
                    yield _parse_uvd_line(tokens, num_joints, path, line_no)
        except UnicodeDecodeError as err:
            raise DatasetFormatError(f'{path}: not a text file (after line {line_no}): '
                                     f'{err}') from err


def read_uvd_labels_with_names(path: str | Path,
                               num_joints: int) -> tuple[list[str] | None, np.ndarray]:
    """Read a whole uvd label file.

    Returns
    -------
    names : list of str, or None
        Name column, None when the file has none.
    uvd : ndarray of shape (N, J, 3), float64
        u, v in pixels, d in mm.
    """
    names: list[str] = []
    rows: list[np.ndarray] = []
    has_names = None
    for name, uvd in iter_uvd_labels(path, num_joints):
        if has_names is None:
            has_names = name is not None
        elif has_names != (name is not None):
            raise DatasetFormatError(f'{path}: some lines have a name column and some do not')
        names.append(name)
        rows.append(uvd)
    if not rows:
        raise DatasetFormatError(f'{path}: no label lines found')
    return (names if has_names else None), np.stack(rows)


def read_uvd_labels(path: str | Path, num_joints: int) -> np.ndarray:
    """Read a uvd label file (with or without a leading name column).

    Returns
    -------
    ndarray of shape (N, J, 3), float64
        u, v in pixels, d in mm.
    """
    return read_uvd_labels_with_names(path, num_joints)[1]


def write_uvd_labels(path: str | Path, uvd: np.ndarray, names: list[str] | None = None,
                     decimals: int = 6) -> None:
    """Write a uvd label file: one line per frame, ``[name] u1 v1 d1 ...``.

    Parameters
    ----------
    uvd : ndarray of shape (N, J, 3)
        u, v in pixels, d in mm.
    names : list of str, optional
        One name per frame (no spaces); no name column when None.
    """
    uvd = np.asarray(uvd, dtype=np.float64)
    if uvd.ndim != 3 or uvd.shape[2] != 3:
        raise ValueError(f'uvd must have shape (N, J, 3), got {uvd.shape}')
    if names is not None and len(names) != len(uvd):
        raise ValueError(f'{len(names)} names for {len(uvd)} frames')
    fmt = f'%.{decimals}f'
    with open(path, 'w', encoding='utf-8') as handle:
        for i, row in enumerate(uvd.reshape(len(uvd), -1)):
            text = ' '.join(fmt % v for v in row)
            handle.write(f'{names[i]} {text}\n' if names is not None else text + '\n')


def _result_header(layout: JointLayout, with_stretched: bool) -> str:
    columns = ['name'] + [f'{j}_{a}' for j in layout.joint_names for a in 'xyz']
    if with_stretched:
        columns += _STRETCHED_COLUMNS
    return (f'{RESULT_MAGIC}\n# layout: {layout.name}\n'
            '# units: mm, camera optical frame (x right, y down, z forward)\n'
            + ','.join(columns) + '\n')


def _format_float(value: float) -> str:
    return 'nan' if math.isnan(value) else str(np.float32(value))


class ResultFileWriter:
    """Write a project result file frame by frame (a context manager).

    Parameters
    ----------
    path : str or Path
        Output ``.csv`` file.
    layout : JointLayout
        Joint order of every frame written.
    with_stretched : bool
        Whether to write the five ``stretched_*`` columns.
    """

    def __init__(self, path: str | Path, layout: JointLayout, with_stretched: bool = False):
        self.path = Path(path)
        self.layout = layout
        self.with_stretched = with_stretched
        self.count = 0
        self._handle: io.TextIOBase | None = None

    def __enter__(self) -> ResultFileWriter:
        self._handle = open(self.path, 'w', encoding='utf-8')
        self._handle.write(_result_header(self.layout, self.with_stretched))
        return self

    def __exit__(self, *exc) -> None:
        self.close()

    def close(self) -> None:
        if self._handle is not None:
            self._handle.close()
            self._handle = None

    def write(self, joints_mm: np.ndarray, stretched: np.ndarray | None = None,
              name: str = '') -> None:
        """Append one frame.

        Parameters
        ----------
        joints_mm : ndarray of shape (J, 3)
            Joints in ``layout`` order, mm, camera optical frame; NaN where unknown.
        stretched : ndarray of shape (5,), bool, optional
            Required when the writer was made ``with_stretched``.
        name : str
            Frame name (no commas), e.g. ``'P0/1/000000_depth.bin'``.
        """
        if self._handle is None:
            raise RuntimeError('ResultFileWriter used outside its "with" block')
        joints = np.asarray(joints_mm, dtype=np.float64)
        if joints.shape != (self.layout.num_joints, 3):
            raise ValueError(f'expected joints of shape ({self.layout.num_joints}, 3) for layout '
                             f'{self.layout.name!r}, got {joints.shape}')
        if ',' in name or '\n' in name:
            raise ValueError(f'frame name must not contain commas or newlines: {name!r}')
        fields = [name] + [_format_float(v) for v in joints.reshape(-1)]
        if self.with_stretched:
            if stretched is None:
                raise ValueError('this result file has stretched columns: pass stretched flags')
            flags = np.asarray(stretched, dtype=bool).reshape(-1)
            if flags.shape != (NUM_FINGERS,):
                raise ValueError(f'stretched must have 5 flags, got shape {flags.shape}')
            fields += ['1' if f else '0' for f in flags]
        self._handle.write(','.join(fields) + '\n')
        self.count += 1


def write_result_file(path: str | Path, joints_mm: np.ndarray, layout: JointLayout,
                      names: list[str] | None = None,
                      stretched: np.ndarray | None = None) -> None:
    """Write a whole project result file.

    Parameters
    ----------
    joints_mm : ndarray of shape (N, J, 3)
        mm, camera optical frame, ``layout`` order.
    names : list of str, optional
        One per frame; empty names when None.
    stretched : ndarray of shape (N, 5), bool, optional
    """
    joints = np.asarray(joints_mm, dtype=np.float64)
    if joints.ndim != 3:
        raise ValueError(f'joints_mm must have shape (N, J, 3), got {joints.shape}')
    with ResultFileWriter(path, layout, with_stretched=stretched is not None) as writer:
        for i in range(len(joints)):
            writer.write(joints[i], None if stretched is None else stretched[i],
                         '' if names is None else names[i])


def read_result_file(path: str | Path) -> tuple[np.ndarray, JointLayout, np.ndarray | None,
                                                 list[str]]:
    """Read a project result file.

    Returns
    -------
    joints_mm : ndarray of shape (N, J, 3), float64
        mm, camera optical frame; NaN where the file says ``nan``.
    layout : JointLayout
    stretched : ndarray of shape (N, 5), bool, or None
        None when the file has no stretched columns.
    names : list of str
    """
    path = Path(path)
    try:
        lines = path.read_text(encoding='utf-8').splitlines()
    except OSError as err:
        raise DatasetFormatError(f'cannot read result file {path}: {err.strerror}') from err
    except UnicodeDecodeError as err:
        raise DatasetFormatError(f'{path}: not a text file: {err}') from err
    if not lines or lines[0].strip() != RESULT_MAGIC:
        raise DatasetFormatError(f'{path}: not an ihpe_ros result file (first line should be '
                                 f'{RESULT_MAGIC!r})')
    layout = None
    header_index = None
    for i, line in enumerate(lines[1:], start=1):
        if line.startswith('# layout:'):
            try:
                layout = layout_by_name(line.split(':', 1)[1].strip())
            except ValueError as err:
                raise DatasetFormatError(f'{path}:{i + 1}: {err}') from err
        elif not line.startswith('#'):
            header_index = i
            break
    if layout is None or header_index is None:
        raise DatasetFormatError(f'{path}: missing "# layout:" line or column header')
    columns = lines[header_index].strip().split(',')
    with_stretched = tuple(columns[-NUM_FINGERS:]) == _STRETCHED_COLUMNS
    expected = _result_header(layout, with_stretched).splitlines()[-1].split(',')
    if columns != expected:
        raise DatasetFormatError(f'{path}: column header does not match layout {layout.name!r} '
                                 f'({len(expected)} columns expected, found {len(columns)})')
    num = 3 * layout.num_joints
    names, rows, flags = [], [], []
    for i, line in enumerate(lines[header_index + 1:], start=header_index + 2):
        if not line.strip():
            continue
        fields = line.rstrip('\n').split(',')
        if len(fields) != len(columns):
            raise DatasetFormatError(f'{path}:{i}: expected {len(columns)} fields, found '
                                     f'{len(fields)}')
        try:
            row = np.array([float(v) for v in fields[1:1 + num]], dtype=np.float64)
            if np.any(np.abs(row[~np.isnan(row)]) > _FLOAT32_MAX):
                raise ValueError('a coordinate is infinite or beyond float32 (NaN marks a '
                                 'joint without an estimate)')
            rows.append(row)
            if with_stretched:
                given = fields[1 + num:]
                if set(given) - {'0', '1'}:
                    raise ValueError(f'stretched flags must be 0 or 1, got {given}')
                flags.append([v == '1' for v in given])
        except ValueError as err:
            raise DatasetFormatError(f'{path}:{i}: {err}') from err
        names.append(fields[0])
    joints = (np.stack(rows) if rows else np.zeros((0, num))).reshape(-1, layout.num_joints, 3)
    stretched = np.array(flags, dtype=bool).reshape(-1, NUM_FINGERS) if with_stretched else None
    return joints, layout, stretched, names


def _is_result_file(path: Path) -> bool:
    try:
        with open(path, encoding='utf-8') as handle:
            return handle.readline().strip() == RESULT_MAGIC
    except (OSError, UnicodeDecodeError):
        return False


def _is_msra_joint_file(path: Path) -> bool:
    try:
        with open(path, encoding='utf-8') as handle:
            return len(handle.readline().split()) == 1
    except (OSError, UnicodeDecodeError):
        return False


def _msra_folder_labels(path: Path) -> tuple[np.ndarray, np.ndarray | None]:
    """The labels of an MSRA15 folder: the dataset root (``P0`` ... ``P8``), one subject's
    folder (``P8``) or one gesture's folder (its ``joint.txt``, and ``stretched.txt`` beside).
    """
    from ihpe_ros.datasets import msra

    if (path / msra.JOINT_FILE).is_file():
        joints = msra.read_msra_joints(path / msra.JOINT_FILE).astype(np.float64)
        beside = path / msra.STRETCHED_FILE
        return joints, (msra.read_stretched(beside) if beside.is_file() else None)
    # (Stretched labels in some folders only would make the stretched metrics cover another
    # set of frames than the rest: an error.)
    is_subject = path.name[:1] in 'Pp' and path.name[1:].isdecimal()
    if is_subject and not any(p.is_dir() and p.name[:1] == 'P' for p in path.iterdir()):
        return msra.read_msra_labels(path.parent, [path.name], all_or_none=True)
    return msra.read_msra_labels(path, all_or_none=True)


def load_joints_file(path: str | Path, format: str, intrinsics: Intrinsics | None = None,
                     stretched_path: str | Path | None = None
                     ) -> tuple[np.ndarray, JointLayout, np.ndarray | None]:
    """Load ground truth or predictions for evaluation, in mm, camera optical frame.

    :func:`load_joints_and_names` without the frame names.
    """
    joints, layout, stretched, _ = load_joints_and_names(path, format, intrinsics,
                                                         stretched_path)
    return joints, layout, stretched


def load_joints_and_names(path: str | Path, format: str, intrinsics: Intrinsics | None = None,
                          stretched_path: str | Path | None = None
                          ) -> tuple[np.ndarray, JointLayout, np.ndarray | None,
                                     list[str] | None]:
    """Load ground truth or predictions for evaluation, in mm, camera optical frame.

    What ``path`` is, is recognised from its content:

    - a project result file (first line ``# ihpe_ros joints v1``): any layout;
    - with ``format='msra'``: an MSRA15 dataset folder (every ``P*/<gesture>/joint.txt`` in
      order, with ``stretched.txt`` in every folder or none), one subject's folder (``P8``) or
      one gesture's, or one MSRA ``joint.txt`` (first line the frame count); joints are
      converted from MSRA's y-up, z-negative frame;
    - otherwise a uvd label file of the format's layout (16 ICVL, 14 NYU or 21 MSRA joints), with
      or without a name column, back-projected with ``intrinsics``.

    Parameters
    ----------
    path : str or Path
    format : {'msra', 'icvl', 'nyu'}
    intrinsics : Intrinsics, optional
        For uvd files; default the ones the published evaluation used
        (:data:`EVALUATION_INTRINSICS`).
    stretched_path : str or Path, optional
        A ``stretched.txt`` file (count line, then five 0/1 flags per frame) overriding any
        stretched flags found with the joints.

    Returns
    -------
    joints_mm : ndarray of shape (N, J, 3), float64
    layout : JointLayout
    stretched : ndarray of shape (N, 5), bool, or None
    names : list of str, or None
        The frames' names where the file has them (result files, uvd files with a name
        column); None for MSRA15 labels, whose order is the dataset's.
    """
    from ihpe_ros.datasets import msra

    if format not in EVALUATION_INTRINSICS:
        raise DatasetFormatError(f'unknown format {format!r}; expected msra, icvl or nyu')
    path = Path(path)
    if not path.exists():
        raise DatasetFormatError(f'joints file {path} does not exist')
    layout = layout_by_name(format)
    stretched = names = None
    if path.is_dir():
        if format != 'msra':
            raise DatasetFormatError(f'{path} is a folder; only --format msra reads a dataset '
                                     'folder (its joint.txt files)')
        joints, stretched = _msra_folder_labels(path)
    elif _is_result_file(path):
        joints, layout, stretched, names = read_result_file(path)
        names = names if any(names) else None       # (written without names: all empty)
    elif format == 'msra' and _is_msra_joint_file(path):
        joints = msra.read_msra_joints(path).astype(np.float64)
        beside = path.with_name(msra.STRETCHED_FILE)
        if beside.is_file():
            stretched = msra.read_stretched(beside)
    else:
        names, uvd = read_uvd_labels_with_names(path, layout.num_joints)
        joints = uvd_to_xyz(uvd, intrinsics or EVALUATION_INTRINSICS[format])
    if stretched_path is not None:
        stretched = msra.read_stretched(stretched_path)
    if stretched is not None and len(stretched) != len(joints):
        raise DatasetFormatError(f'{len(stretched)} stretched-flag rows for {len(joints)} frames '
                                 f'in {path}')
    return joints, layout, stretched, names
