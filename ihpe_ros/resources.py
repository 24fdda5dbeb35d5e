# Copyright 2026 The ihpe_ros authors. Licensed under the Apache License, Version 2.0.
"""Where the shipped ``models/`` and ``msg_samples/`` are, however ihpe_ros was installed.

The data has one layout everywhere: a *share folder* holding ``package.xml``, ``launch/``,
``config/``, ``models/`` and ``msg_samples/``. It is, in the order looked at:

1. ``source`` -- the repository root, when this module runs from a source checkout (or an
   editable ``pip install -e .``, or a colcon ``--symlink-install``, whose files resolve to it);
2. ``ament`` -- ``<prefix>/share/ihpe_ros`` of the ament index (``ament_index_python`` when it is
   importable, else the ``AMENT_PREFIX_PATH`` folders holding
   ``share/ament_index/resource_index/packages/ihpe_ros``), which is how ``ros2 run`` finds a
   colcon or apt install. An indexed prefix that does not hold this module is passed over when
   the next way finds the share folder of the running copy (e.g. a pip install in a venv while a
   ROS workspace with another copy is sourced);
3. ``prefix`` -- ``<prefix>/share/ihpe_ros`` of the install prefix holding this module
   (``<prefix>/lib/pythonX.Y/site-packages/ihpe_ros``): a non-editable ``pip install .`` (the
   wheel carries the data as ``data_files``) or a colcon install without a sourced workspace;
4. ``metadata`` -- the ``share/ihpe_ros/package.xml`` listed in the installed distribution's
   ``RECORD`` (unusual pip schemes).

``IHPE_ROS_MODELS`` and ``IHPE_ROS_SAMPLES`` override :func:`models_dir` and
:func:`samples_dir`.
"""

from __future__ import annotations

import os
from dataclasses import dataclass
from pathlib import Path

from ihpe_ros.errors import IhpeError, ModelFileError

__all__ = [
    'MODELS_ENV',
    'PACKAGE',
    'SAMPLES_ENV',
    'ShareLocation',
    'locate_share',
    'models_dir',
    'samples_dir',
    'share_dir',
]

#: The ROS package / distribution name.
PACKAGE = 'ihpe_ros'
#: Environment variable naming a models folder to use instead of the shipped one.
MODELS_ENV = 'IHPE_ROS_MODELS'
#: Environment variable naming a samples folder to use instead of the shipped one.
SAMPLES_ENV = 'IHPE_ROS_SAMPLES'

_MARKER = Path('share') / 'ament_index' / 'resource_index' / 'packages' / PACKAGE
#: How many folders above the package folder an install prefix may be
#: (``<prefix>/lib/python3.12/site-packages/ihpe_ros`` is 4).
_PREFIX_DEPTH = 4


@dataclass(frozen=True)
class ShareLocation:
    """A found share folder.

    Attributes
    ----------
    path : Path
        The folder holding ``package.xml``, ``models/``, ``msg_samples/``, ``launch/`` and
        ``config/``.
    how : str
        Which way found it: ``'source'``, ``'ament'``, ``'prefix'`` or ``'metadata'``.
    """

    path: Path
    how: str


def _package_dir() -> Path:
    """The folder of the imported ``ihpe_ros`` package (symlinks kept, not resolved)."""
    return Path(__file__).absolute().parent


def _is_share(folder: Path) -> bool:
    return (folder / 'package.xml').is_file()


def _source_root() -> Path | None:
    """The repository root when this module is a source checkout's file."""
    root = Path(__file__).resolve().parent.parent
    xml = root / 'package.xml'
    if not (xml.is_file() and (root / 'setup.py').is_file()):
        return None
    try:
        text = xml.read_text(encoding='utf-8')
    except OSError:
        return None
    return root if f'<name>{PACKAGE}</name>' in text else None


def _ament_prefixes() -> list[Path]:
    """Install prefixes that the ament index lists for ihpe_ros, first (overlay) first."""
    try:
        from ament_index_python.packages import PackageNotFoundError, get_package_prefix
    except ImportError:
        prefixes = []
        for entry in os.environ.get('AMENT_PREFIX_PATH', '').split(os.pathsep):
            if entry and (Path(entry) / _MARKER).is_file():
                prefixes.append(Path(entry))
        return prefixes
    try:
        return [Path(get_package_prefix(PACKAGE))]
    except (PackageNotFoundError, ValueError):
        return []


def _prefix_share() -> Path | None:
    """``<prefix>/share/ihpe_ros`` of the install prefix that holds this module, if any."""
    for parent in list(_package_dir().parents)[:_PREFIX_DEPTH]:
        share = parent / 'share' / PACKAGE
        if _is_share(share):
            return share
    return None


def _metadata_share() -> Path | None:
    """The share folder listed in the installed distribution's RECORD, if any."""
    from importlib import metadata

    try:
        dist = metadata.distribution(PACKAGE)
    except metadata.PackageNotFoundError:
        return None
    for item in dist.files or ():
        if item.parts[-3:] == ('share', PACKAGE, 'package.xml'):
            share = Path(str(dist.locate_file(item))).resolve().parent
            if _is_share(share):
                return share
    return None


def _holds_this_module(prefix: Path) -> bool:
    try:
        _package_dir().relative_to(prefix.absolute())
    except ValueError:
        return False
    return True


def locate_share() -> ShareLocation | None:
    """Find the share folder of the running ihpe_ros (see the module docstring for the order).

    Returns
    -------
    ShareLocation or None
        The folder and the way it was found; None when no way finds one.
    """
    root = _source_root()
    if root is not None:
        return ShareLocation(root, 'source')
    own = _prefix_share()
    for prefix in _ament_prefixes():
        share = prefix / 'share' / PACKAGE
        if _is_share(share) and (own is None or _holds_this_module(prefix)):
            return ShareLocation(share, 'ament')
    if own is not None:
        return ShareLocation(own, 'prefix')
    meta = _metadata_share()
    if meta is not None:
        return ShareLocation(meta, 'metadata')
    return None


def share_dir() -> Path | None:
    """The folder holding the shipped ``package.xml``, ``models/``, ``msg_samples/`` and so on.

    Returns
    -------
    Path or None
        The repository root in a source checkout, ``<prefix>/share/ihpe_ros`` when installed,
        None when it cannot be found.
    """
    found = locate_share()
    return None if found is None else found.path


def _override(env: str) -> Path | None:
    value = os.environ.get(env, '')
    if not value:
        return None
    folder = Path(value).expanduser()
    if not folder.is_dir():
        raise IhpeError(f'{env} must name an existing folder, found {value!r}')
    return folder


def _not_found(what: str, env: str) -> str:
    return (
        f'cannot find the {what}/ folder shipped with {PACKAGE}: not a source checkout, no '
        f'{PACKAGE} in the ament index (AMENT_PREFIX_PATH), no share/{PACKAGE} in the install '
        f'prefix of {_package_dir()}; reinstall it (pip install . or colcon build) or set {env}')


def models_dir() -> Path:
    """The folder of the shipped model files (``$IHPE_ROS_MODELS`` when set).

    Returns
    -------
    Path
        ``<share>/models``; it may be missing or empty when no model is shipped, in which case
        loading a model file from it fails with the model loader's own error.

    Raises
    ------
    ModelFileError
        When no share folder is found or ``IHPE_ROS_MODELS`` names no folder.
    """
    try:
        folder = _override(MODELS_ENV)
    except IhpeError as err:
        raise ModelFileError(str(err)) from None
    if folder is not None:
        return folder
    share = share_dir()
    if share is None:
        raise ModelFileError(_not_found('models', MODELS_ENV))
    return share / 'models'


def samples_dir() -> Path:
    """The folder of the shipped sample bags and their ground truth (``$IHPE_ROS_SAMPLES``).

    Returns
    -------
    Path
        ``<share>/msg_samples``.

    Raises
    ------
    IhpeError
        When no share folder is found or ``IHPE_ROS_SAMPLES`` names no folder.
    """
    folder = _override(SAMPLES_ENV)
    if folder is not None:
        return folder
    share = share_dir()
    if share is None:
        raise IhpeError(_not_found('msg_samples', SAMPLES_ENV))
    return share / 'msg_samples'
