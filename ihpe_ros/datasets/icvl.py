# Copyright 2026 The ihpe_ros authors. Licensed under the Apache License, Version 2.0.
"""ICVL hand posture dataset: reader and writer.

Depth images are 320x240 16-bit PNG, mm. A label file has one line per frame,
``name u1 v1 d1 ... u16 v16 d16`` (pixels and mm, ICVL16 joint order: palm; thumb, index, middle,
ring, pinky each root, mid, tip). The dataset's own files (``Training/labels.txt``,
``Testing/test_seq_1.txt`` and ``test_seq_2.txt``) have the name column, relative to the
``Depth`` folder beside them (``Training/Depth/201403121135/image_0000.png``); some re-published
ground-truth files do not, and take a list file of names. Frames use f = 241.42, centre
(160, 120); the published evaluation of the test set back-projects with
:data:`ihpe_ros.camera.ICVL_INTRINSICS` instead (see :mod:`ihpe_ros.datasets.results`).

``Training/labels.txt`` lists frames that are not in the published archive; like the public
loaders, the reader skips a listed image that does not exist (logged: the first few by name,
then the count), and raises for one that exists but does not read.
"""

from __future__ import annotations

import logging
from collections.abc import Callable, Iterator
from pathlib import Path

import numpy as np

from ihpe_ros.camera import MSRA_INTRINSICS, Intrinsics
from ihpe_ros.datasets.missing import MissingFiles
from ihpe_ros.errors import DatasetFormatError, ImageDecodeError
from ihpe_ros.frames import LabelledFrame, check_dataset_camera
from ihpe_ros.joints import ICVL16, JointLayout

__all__ = [
    'ICVL_IMAGE_INTRINSICS',
    'IcvlWriter',
    'default_label_file',
    'iter_icvl',
    'read_icvl_depth',
    'write_icvl_depth',
]

#: The camera of ICVL's depth images: f = 241.42, centre (160, 120), 320x240.
ICVL_IMAGE_INTRINSICS = MSRA_INTRINSICS

_LOG = logging.getLogger(__name__)


def read_icvl_depth(path: str | Path) -> np.ndarray:
    """Read a 16-bit PNG depth image.

    Returns
    -------
    ndarray of shape (H, W), uint16
        Depth, mm, 0 = invalid.
    """
    import cv2

    image = cv2.imread(str(path), cv2.IMREAD_UNCHANGED)
    if image is None:
        raise ImageDecodeError(f'cannot read depth image {path}')
    if image.ndim != 2 or image.dtype != np.uint16:
        raise ImageDecodeError(f'{path}: expected a one-channel 16-bit PNG, found dtype '
                               f'{image.dtype} shape {image.shape}')
    return image


def write_icvl_depth(path: str | Path, depth_mm: np.ndarray) -> None:
    """Write ``(H, W)`` depth in mm as a 16-bit PNG (rounded, clipped to 0..65535)."""
    import cv2

    depth = np.clip(np.rint(np.asarray(depth_mm, dtype=np.float64)), 0, 65535).astype(np.uint16)
    if not cv2.imwrite(str(path), depth):
        raise ImageDecodeError(f'cannot write depth image {path}')


def _resolve(root: Path, path: str | Path) -> Path:
    """``path`` itself when absolute or found as given, else in ``root``, else in ``root``'s
    parent (where the dataset keeps its label files beside the ``Depth`` folder); when it is
    nowhere, ``root / path``, or ``path`` itself when it already starts with ``root`` (the
    caller's error then names it once)."""
    path = Path(path)
    if path.is_absolute() or path.exists():
        return path
    for folder in (root, root.parent):
        if (folder / path).exists():
            return folder / path
    return path if path.parts[:len(root.parts)] == root.parts else root / path


def default_label_file(root: str | Path) -> Path:
    """``labels.txt`` in ``root`` or else in its parent (``Training/labels.txt`` beside
    ``Training/Depth``); ``root / 'labels.txt'`` when neither exists (the error then names it)."""
    root = Path(root)
    for folder in (root, root.parent):
        if (folder / 'labels.txt').is_file():
            return folder / 'labels.txt'
    return root / 'labels.txt'


def _image_folder(root: Path, name: str) -> Path:
    """Where the label file's image names are: ``root``, or its ``Depth`` folder (the
    dataset's layout, when ``root`` is the folder of the label file)."""
    if not (root / name).is_file() and (root / 'Depth' / name).is_file():
        return root / 'Depth'
    return root


def iter_labelled_images(root: str | Path, label_file: str | Path, layout: JointLayout,
                         intrinsics: Intrinsics, read_depth: Callable[[Path], np.ndarray],
                         list_file: str | Path | None = None) -> Iterator[LabelledFrame]:
    """Stream frames of a dataset made of depth images and a uvd label file (ICVL, NYU).

    Parameters
    ----------
    root : str or Path
        Folder the image names are relative to, or whose ``Depth`` folder they are relative
        to (settled by the first listed image found).
    label_file : str or Path
        uvd label file (relative to ``root`` if not found as given).
    layout : JointLayout
        Joint order of the label lines.
    intrinsics : Intrinsics
        Camera of the images, also used to back-project the labels.
    read_depth : callable
        Reads one image file into an ``(H, W)`` depth array in mm.
    list_file : str or Path, optional
        One image name per line, for label files without a name column.

    Yields
    ------
    LabelledFrame
        ``depth_mm`` (H, W) as ``read_depth`` gives it, mm; ``joints_mm`` (J, 3) float32 mm,
        optical frame, in ``layout``'s order; listed images that do not exist are skipped
        (logged).
    """
    from ihpe_ros.datasets.results import iter_uvd_labels

    root = Path(root)
    label_path = _resolve(root, label_file)
    names = None
    if list_file is not None:
        names_path = _resolve(root, list_file)
        try:
            lines = names_path.read_text(encoding='utf-8').splitlines()
        except OSError as err:
            raise DatasetFormatError(f'cannot read list file {names_path}: '
                                     f'{err.strerror}') from err
        except UnicodeDecodeError as err:
            raise DatasetFormatError(f'{names_path}: not a text file: {err}') from err
        names = [line.strip() for line in lines if line.strip()]
    images: Path | None = None
    missing = MissingFiles(_LOG, f'listed in {label_path} but not found')
    for index, (name, uvd) in enumerate(iter_uvd_labels(label_path, layout.num_joints)):
        if name is None:
            if names is None:
                raise DatasetFormatError(f'{label_path} has no name column, so the image of '
                                         'each line is unknown: use a label file with names '
                                         '("NAME u1 v1 d1 ..."; the command line reads only '
                                         'those), or give the reader a list_file of image '
                                         'names, one per line')
            if index >= len(names):
                raise DatasetFormatError(f'{label_path} has more lines than the list file '
                                         f'({len(names)} names)')
            name = names[index]
        folder = images if images is not None else _image_folder(root, name)
        path = folder / name
        if not path.is_file():
            missing.add(path)
            continue
        images = folder           # (settled by the first image found)
        depth = read_depth(path)
        if depth.shape != (intrinsics.height, intrinsics.width):
            raise DatasetFormatError(f'{path}: image is {depth.shape[1]}x{depth.shape[0]}, '
                                     f'expected {intrinsics.width}x{intrinsics.height}')
        joints = intrinsics.unproject(uvd).astype(np.float32)
        parts = Path(name).parts
        yield LabelledFrame(depth_mm=depth, intrinsics=intrinsics, joints_mm=joints,
                            layout=layout, subject=parts[0] if len(parts) > 1 else '',
                            name=name)
    missing.finish(images is not None,
                   lambda n: f'none of the {n} images listed in {label_path} is in {root} or '
                             f'{root / "Depth"}: is --data the folder of the images (or of '
                             f'their Depth folder)?',
                   lambda n: f'{n} images listed in {label_path} were not found and were '
                             f'skipped')


def iter_icvl(root: str | Path, label_file: str | Path | None = None,
              list_file: str | Path | None = None,
              intrinsics: Intrinsics = ICVL_IMAGE_INTRINSICS) -> Iterator[LabelledFrame]:
    """Stream ICVL frames.

    Parameters
    ----------
    root : str or Path
        The dataset's ``Training`` or ``Testing`` folder (the image names are then found in its
        ``Depth`` folder), or the folder the names are relative to (e.g. ``Training/Depth``).
    label_file : str or Path
        e.g. ``labels.txt`` or ``test_seq_1.txt``; lines ``name u1 v1 d1 ... u16 v16 d16``.
        Looked for as given, then in ``root``, then in ``root``'s parent; default
        :func:`default_label_file` (``labels.txt`` in ``root`` or its parent).
    list_file : str or Path, optional
        Image names, one per line, for a label file without a name column.
    intrinsics : Intrinsics
        Camera of the images (f = 241.42, centre (160, 120)).

    Yields
    ------
    LabelledFrame
        ``depth_mm`` (240, 320) uint16 mm; ``joints_mm`` (16, 3) float32 mm, optical frame, ICVL16
        order; ``subject`` the first folder of the name; ``name`` as in the label file.
    """
    if label_file is None:
        label_file = default_label_file(root)
    return iter_labelled_images(root, label_file, ICVL16, intrinsics, read_icvl_depth, list_file)


class UvdImageWriter:
    """Write frames as depth images plus a uvd label file with a name column (context manager).

    Parameters
    ----------
    root : str or Path
        Output folder.
    layout : JointLayout
        Joint layout every frame must have.
    write_depth : callable
        ``write_depth(path, depth_mm)`` writes one image.
    label_name : str
        Label file name inside ``root``.
    """

    def __init__(self, root: str | Path, layout: JointLayout,
                 write_depth: Callable[[Path, np.ndarray], None], label_name: str,
                 camera: Intrinsics, dataset: str):
        self.root = Path(root)
        self.layout = layout
        self.camera = camera
        self.dataset = dataset
        self.label_path = self.root / label_name
        self.count = 0
        self._write_depth = write_depth
        self._handle = None

    def __enter__(self):
        self.root.mkdir(parents=True, exist_ok=True)
        self._handle = open(self.label_path, 'w', encoding='utf-8')
        return self

    def __exit__(self, exc_type, exc, tb) -> None:
        self.close()

    def close(self) -> None:
        if self._handle is not None:
            self._handle.close()
            self._handle = None

    def write(self, frame: LabelledFrame) -> Path:
        """Store one frame's image (at ``frame.name`` when it ends in ``.png``, else a numbered
        name) and append its label line, projected with ``frame.intrinsics``."""
        if self._handle is None:
            raise RuntimeError('writer used outside its "with" block')
        if frame.joints_mm is None or frame.layout.name != self.layout.name:
            raise DatasetFormatError(
                f'this writer needs {self.layout.name} joints, frame {frame.name!r} has '
                f'{"none" if frame.joints_mm is None else frame.layout.name}')
        check_dataset_camera(frame, self.camera, self.dataset)
        name = frame.name if frame.name.endswith('.png') else f'image_{self.count:06d}.png'
        if ' ' in name or Path(name).is_absolute() or '..' in Path(name).parts:
            raise DatasetFormatError(f'frame name {name!r} must be a relative path without spaces')
        path = self.root / name
        path.parent.mkdir(parents=True, exist_ok=True)
        self._write_depth(path, frame.depth_mm)
        uvd = frame.intrinsics.project(np.asarray(frame.joints_mm, dtype=np.float64))
        self._handle.write(name + ' ' + ' '.join(repr(float(v)) for v in uvd.reshape(-1)) + '\n')
        self.count += 1
        return path


class IcvlWriter(UvdImageWriter):
    """Write ICVL16 frames as 16-bit PNG images plus ``labels.txt`` (a context manager)."""

    def __init__(self, root: str | Path, label_name: str = 'labels.txt'):
        super().__init__(root, ICVL16, write_icvl_depth, label_name, ICVL_IMAGE_INTRINSICS,
                         'ICVL')
