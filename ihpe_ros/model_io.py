# Copyright 2026 The ihpe_ros authors. Licensed under the Apache License, Version 2.0.
"""Model files: arrays in ``NAME.npz`` plus a ``NAME.json`` manifest; no pickle anywhere.

The manifest records the format version, the model kind, an ``arrays`` table (name -> shape and
dtype), the sha256 of the ``.npz``, the library versions that wrote it, and whatever the caller
adds (joint layout, feature settings, training data, metrics). :func:`load_model` checks all of it
and raises :class:`~ihpe_ros.errors.ModelFileError` naming the file and the problem.
"""

from __future__ import annotations

import hashlib
import io
import json
import platform
import zipfile
import zlib
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path
from typing import Any

import numpy as np

from ihpe_ros.errors import ModelFileError

__all__ = ['FORMAT_VERSION', 'inconsistent_model', 'load_model', 'model_paths',
           'require_msra_layout', 'save_model']

#: Version of the on-disk layout; files of another version are refused.
FORMAT_VERSION = 1


def model_paths(path: str | Path, name: str = 'model') -> tuple[Path, Path]:
    """Return ``(npz, json)`` paths for ``path``.

    ``path`` may be a directory (then ``name.npz`` / ``name.json`` inside it), a path without
    extension, or a path to either the ``.npz`` or the ``.json`` file.
    """
    path = Path(path)
    if path.is_dir():
        path = path / name
    elif path.suffix in ('.npz', '.json'):
        path = path.with_suffix('')
    return path.with_name(path.name + '.npz'), path.with_name(path.name + '.json')


def _sha256(path: Path) -> str:
    digest = hashlib.sha256()
    with open(path, 'rb') as stream:
        for block in iter(lambda: stream.read(1 << 20), b''):
            digest.update(block)
    return digest.hexdigest()


def _library_versions() -> dict[str, str]:
    versions = {'python': platform.python_version(), 'numpy': np.__version__}
    try:
        import sklearn
        versions['scikit-learn'] = sklearn.__version__
    except ImportError:  # pragma: no cover - training always has sklearn
        pass
    try:
        from ihpe_ros import __version__
        versions['ihpe_ros'] = __version__
    except ImportError:  # pragma: no cover
        pass
    return versions


def _jsonable(value: Any) -> Any:
    if isinstance(value, dict):
        return {str(k): _jsonable(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [_jsonable(v) for v in value]
    if isinstance(value, np.ndarray):
        return value.tolist()
    if isinstance(value, np.generic):
        return value.item()
    return value


def _write_npz(path: Path, arrays: dict[str, np.ndarray], min_saving: float = 0.1) -> None:
    """``np.savez`` with per-member compression: deflated where that saves ``min_saving``."""
    with zipfile.ZipFile(path, 'w', allowZip64=True) as archive:
        for key, value in arrays.items():
            buffer = io.BytesIO()
            np.lib.format.write_array(buffer, value, allow_pickle=False)
            raw = buffer.getvalue()
            packed_size = len(zlib.compress(raw, 6))
            method = (zipfile.ZIP_DEFLATED if packed_size < (1.0 - min_saving) * len(raw)
                      else zipfile.ZIP_STORED)
            info = zipfile.ZipInfo(key + '.npy', date_time=(1980, 1, 1, 0, 0, 0))
            info.compress_type = method
            archive.writestr(info, raw)


def save_model(path: str | Path, arrays: dict[str, np.ndarray], manifest: dict[str, Any],
               name: str = 'model') -> tuple[Path, Path]:
    """Write ``arrays`` to ``NAME.npz`` and ``manifest`` to ``NAME.json``.

    The ``.npz`` is a plain NumPy archive; members that deflate well are deflated, the others
    (the float16 leaf values, most of a forest's bytes) are stored, which loads faster at
    almost the same size.

    Parameters
    ----------
    path : str or Path
        Existing directory (files ``name.npz``/``name.json`` inside) or a path without
        extension (its parent directory is created if missing).
    arrays : dict of str to ndarray
        Numeric arrays only (no object dtype).
    manifest : dict
        Must hold ``kind`` (str). ``format_version``, ``arrays``, ``npz_sha256`` and
        ``library_versions`` are filled in.
    name : str
        File stem used when ``path`` is a directory.

    Returns
    -------
    (Path, Path)
        The ``.npz`` and ``.json`` paths written.
    """
    if 'kind' not in manifest:
        raise ValueError('a model manifest needs a "kind"')
    npz_path, json_path = model_paths(path, name)
    npz_path.parent.mkdir(parents=True, exist_ok=True)
    table = {}
    clean = {}
    for key, value in arrays.items():
        value = np.ascontiguousarray(value)
        if value.dtype.kind not in 'biuf':
            raise ValueError(f'model array {key!r} has dtype {value.dtype}; only numeric arrays '
                             'can be saved')
        clean[key] = value
        table[key] = {'shape': list(value.shape), 'dtype': value.dtype.str}
    _write_npz(npz_path, clean)
    full = dict(_jsonable(manifest))
    full.update(format_version=FORMAT_VERSION, arrays=table, npz_file=npz_path.name,
                npz_sha256=_sha256(npz_path), npz_bytes=npz_path.stat().st_size,
                library_versions=_library_versions())
    json_path.write_text(json.dumps(full, indent=2, sort_keys=True) + '\n', encoding='utf-8')
    return npz_path, json_path


def _require_files(*paths: Path) -> None:
    """Raise :class:`~ihpe_ros.errors.ModelFileError` for the first of ``paths`` not a file.

    Parameters
    ----------
    *paths : Path
        Files checked in order (the manifest first, then the archive).
    """
    for p in paths:
        if not p.is_file():
            raise ModelFileError(f'model file {str(p)!r} does not exist')


def _read_manifest(json_path: Path) -> dict[str, Any]:
    """Parse the manifest ``json_path``, which must hold a JSON object.

    Parameters
    ----------
    json_path : Path
        The ``.json`` manifest (UTF-8).

    Returns
    -------
    dict
        The manifest as written by :func:`save_model` (not yet checked).

    Raises
    ------
    ModelFileError
        Unreadable, not UTF-8, not JSON, or not a JSON object.
    """
    try:
        manifest = json.loads(json_path.read_text(encoding='utf-8'))
    except (OSError, UnicodeDecodeError, json.JSONDecodeError) as err:
        raise ModelFileError(f'model manifest {str(json_path)!r} is not valid JSON: '
                             f'{err}') from err
    if not isinstance(manifest, dict):
        raise ModelFileError(f'model manifest {str(json_path)!r} must hold a JSON object')
    return manifest


def _check_version_and_kind(json_path: Path, manifest: dict[str, Any], kind: str | None) -> None:
    """Refuse a manifest of another :data:`FORMAT_VERSION` or (when ``kind`` is given) kind.

    Parameters
    ----------
    json_path : Path
        The manifest's path, for the messages.
    manifest : dict
        The parsed manifest.
    kind : str, optional
        Expected ``manifest['kind']``; ``None`` accepts any.

    Raises
    ------
    ModelFileError
        ``format_version`` is not :data:`FORMAT_VERSION`, or ``kind`` does not match.
    """
    version = manifest.get('format_version')
    if version != FORMAT_VERSION:
        raise ModelFileError(f'model manifest {str(json_path)!r} has format_version {version!r}; '
                             f'this ihpe_ros reads format_version {FORMAT_VERSION}')
    if kind is not None and manifest.get('kind') != kind:
        raise ModelFileError(f'model {str(json_path)!r} is of kind {manifest.get("kind")!r}, '
                             f'expected {kind!r}')


def _check_sha256(npz_path: Path, recorded: Any) -> None:
    """Check that the archive's sha256 is the one its manifest ``recorded``.

    Parameters
    ----------
    npz_path : Path
        The ``.npz`` archive (read in full).
    recorded : str or None
        ``manifest['npz_sha256']``: 64 lower-case hex digits, or ``None`` if missing.

    Raises
    ------
    ModelFileError
        The digests differ (corrupt archive, or an archive of another manifest).
    """
    digest = _sha256(npz_path)
    if digest != recorded:
        raise ModelFileError(f'model file {str(npz_path)!r} has sha256 {digest}, but its manifest '
                             f'records {recorded!r}: the file is corrupt or does not belong to '
                             'this manifest')


def _read_npz(npz_path: Path) -> dict[str, np.ndarray]:
    """Read every array of ``npz_path`` into memory, refusing pickled (object) arrays.

    Parameters
    ----------
    npz_path : Path
        The ``.npz`` archive.

    Returns
    -------
    dict of str to ndarray
        Member name (without ``.npy``) -> array, in archive order.

    Raises
    ------
    ModelFileError
        Not a zip archive, truncated, a member fails its CRC or is not a ``.npy`` array, an
        array would need pickle, or one declares a shape too large for memory.
    """
    arrays: dict[str, np.ndarray] = {}
    try:
        loaded = np.load(npz_path, allow_pickle=False)
        if not isinstance(loaded, np.lib.npyio.NpzFile):
            # (np.load reads a bare .npy file as one array.)
            raise ModelFileError(f'model file {str(npz_path)!r} is a single .npy array, not an '
                                 '.npz archive')
        with loaded as archive:
            for key in archive.files:
                value = archive[key]
                if not isinstance(value, np.ndarray):
                    # (NpzFile returns the raw bytes of a member that is not a .npy file.)
                    raise ModelFileError(f'model file {str(npz_path)!r}: member {key!r} is not '
                                         'a .npy array')
                arrays[key] = value
    except (OSError, ValueError, zipfile.BadZipFile, EOFError) as err:
        raise ModelFileError(f'model file {str(npz_path)!r} cannot be read as an .npz archive: '
                             f'{err}') from err
    except MemoryError as err:
        raise ModelFileError(f'model file {str(npz_path)!r} declares an array too large to '
                             f'load: {err}') from err
    return arrays


def _check_array_table(npz_path: Path, arrays: dict[str, np.ndarray], table: Any) -> None:
    """Check that ``arrays`` are exactly the manifest's ``table`` (names, shapes, dtypes).

    Parameters
    ----------
    npz_path : Path
        The archive's path, for the messages.
    arrays : dict of str to ndarray
        What :func:`_read_npz` read.
    table : dict
        ``manifest['arrays']``: name -> ``{'shape': list of int, 'dtype': numpy dtype str}``.

    Raises
    ------
    ModelFileError
        Other array names, or an array whose shape or dtype (byte order included) differs.
    """
    if not isinstance(table, dict) or not all(_is_array_entry(e) for e in table.values()):
        raise ModelFileError(f'the manifest of {str(npz_path)!r} has a malformed array table '
                             '(expected name -> {"shape": [...], "dtype": "..."}): '
                             f'{table!r:.200}')
    if set(table) != set(arrays):
        raise ModelFileError(f'model file {str(npz_path)!r} holds arrays {sorted(arrays)}, but '
                             f'its manifest lists {sorted(table)}')
    for key, value in arrays.items():
        entry = table[key]
        # (_is_array_entry checked above that each entry has a list shape and a dtype string.)
        if list(value.shape) != entry['shape'] or value.dtype.str != entry['dtype']:
            raise ModelFileError(f'array {key!r} of {str(npz_path)!r} has shape {value.shape} '
                                 f'dtype {value.dtype.str}; manifest says {entry}')


def _is_array_entry(entry: Any) -> bool:
    """Whether ``entry`` is ``{'shape': list of int, 'dtype': str, ...}``."""
    if not isinstance(entry, dict) or not isinstance(entry.get('dtype'), str):
        return False
    shape = entry.get('shape')
    return isinstance(shape, list) and all(
        isinstance(n, int) and not isinstance(n, bool) for n in shape)


def _shape_differs(shape: tuple[int, ...], pattern: tuple[int | None, ...]) -> bool:
    """Whether ``shape`` does not fit ``pattern``: another length, or another size on an axis
    where ``pattern`` is not ``None``."""
    return len(pattern) != len(shape) or any(
        s is not None and s != v for s, v in zip(pattern, shape))


def _check_expected(npz_path: Path, arrays: dict[str, np.ndarray],
                    expected: dict[str, tuple[tuple[int | None, ...] | None, str | None]],
                    ) -> None:
    """Check the arrays the caller needs: present, with the expected shape and dtype kind.

    Parameters
    ----------
    npz_path : Path
        The archive's path, for the messages.
    arrays : dict of str to ndarray
        What :func:`_read_npz` read.
    expected : dict
        ``array name -> (shape or None, dtype kinds or None)`` as in :func:`load_model`.

    Raises
    ------
    ModelFileError
        A listed array is missing, or has another shape or dtype kind.
    """
    for key, (shape, dtype_kind) in expected.items():
        if key not in arrays:
            raise ModelFileError(f'model file {str(npz_path)!r} lacks array {key!r}')
        value = arrays[key]
        if shape is not None and _shape_differs(value.shape, shape):
            raise ModelFileError(f'array {key!r} of {str(npz_path)!r} has shape {value.shape}, '
                                 f'expected {tuple(shape)}')
        if dtype_kind is not None and value.dtype.kind not in dtype_kind:
            raise ModelFileError(f'array {key!r} of {str(npz_path)!r} has dtype {value.dtype}, '
                                 f'expected kind {dtype_kind!r}')


def load_model(path: str | Path, kind: str | None = None, name: str = 'model',
               expected: dict[str, tuple[tuple[int | None, ...] | None, str | None]] | None = None,
               ) -> tuple[dict[str, np.ndarray], dict[str, Any]]:
    """Load and validate a model written by :func:`save_model`.

    Parameters
    ----------
    path : str or Path
        Directory, path without extension, or the ``.npz`` / ``.json`` path.
    kind : str, optional
        Expected ``manifest['kind']``.
    name : str
        File stem used when ``path`` is a directory.
    expected : dict, optional
        ``array name -> (shape or None, dtype kind or None)``; ``None`` entries in a shape match
        any length. Listed arrays must exist and match.

    Returns
    -------
    arrays : dict of str to ndarray
    manifest : dict

    Raises
    ------
    ModelFileError
        Missing file, unreadable manifest, other format version or kind, checksum mismatch,
        corrupt or truncated archive, missing array or wrong shape/dtype.
    """
    npz_path, json_path = model_paths(path, name)
    _require_files(json_path, npz_path)
    manifest = _read_manifest(json_path)
    _check_version_and_kind(json_path, manifest, kind)
    _check_sha256(npz_path, manifest.get('npz_sha256'))
    arrays = _read_npz(npz_path)
    _check_array_table(npz_path, arrays, manifest.get('arrays', {}))
    _check_expected(npz_path, arrays, expected or {})
    return arrays, manifest


@contextmanager
def inconsistent_model(what: str, directory: str | Path) -> Iterator[None]:
    """Turn a ``KeyError``, ``TypeError``, ``ValueError``, ``AttributeError`` or ``IndexError``
    raised while building a model from
    what :func:`load_model` read into a :class:`~ihpe_ros.errors.ModelFileError` naming ``what``
    (e.g. ``'voting model'``) and the folder."""
    try:
        yield
    except (KeyError, TypeError, ValueError, AttributeError, IndexError) as err:
        raise ModelFileError(f'{what} in {str(directory)!r} is inconsistent: {err}') from err


def require_msra_layout(manifest: dict) -> None:
    """Raise ValueError unless the manifest's ``joint_layout`` is ``'msra'`` (the refinement's
    models work on MSRA's 21 joints; use inside :func:`inconsistent_model`)."""
    layout = manifest.get('joint_layout')
    if layout != 'msra':
        raise ValueError(f"joint_layout is {layout!r}; this model must be trained on MSRA-layout "
                         "joints ('msra')")
