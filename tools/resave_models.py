# Copyright 2026 The ihpe_ros authors. Licensed under the Apache License, Version 2.0.
"""Rewrite model files in the current on-disk layout, keeping their arrays and manifests.

    python tools/resave_models.py models/

Every model in the folder is loaded by its class (validated, no pickle) and saved again, so its
arrays take the current layout; the manifest (command, training data, metrics, the library
versions it was trained with) is kept, and the checksum and size are renewed.
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

from ihpe_ros.cascade import CascadedHandRegressor
from ihpe_ros.finger_namer import FingerNamer
from ihpe_ros.finger_verifier import FingerVerifier
from ihpe_ros.model_io import load_model
from ihpe_ros.voting import VotingForest

#: Manifest kind -> model class with load(folder) and save(folder, extra_manifest).
_CLASSES = {'cascade': CascadedHandRegressor, 'voting': VotingForest,
            'finger_verifier': FingerVerifier, 'finger_namer': FingerNamer}

#: Manifest fields save_model fills in itself.
_AUTO = ('format_version', 'arrays', 'npz_file', 'npz_sha256', 'npz_bytes')


def resave(folder: Path, name: str) -> tuple[int, int]:
    """Rewrite ``folder/name.npz|json``; returns the .npz size before and after, bytes."""
    before = (folder / f'{name}.npz').stat().st_size
    _, manifest = load_model(folder, name=name)
    model = _CLASSES[manifest['kind']].load(folder)
    trained_with = manifest.get('library_versions')
    npz, json_path = model.save(folder, extra_manifest={k: v for k, v in manifest.items()
                                                        if k not in _AUTO})
    if trained_with is not None:
        full = json.loads(json_path.read_text())
        full['library_versions'] = trained_with
        json_path.write_text(json.dumps(full, indent=2, sort_keys=True) + '\n')
    return before, npz.stat().st_size


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument('folder', type=Path)
    args = parser.parse_args()
    for manifest in sorted(args.folder.glob('*.json')):
        before, after = resave(args.folder, manifest.stem)
        print(f'{manifest.stem}: {before / 1e6:.2f} -> {after / 1e6:.2f} MB')
    return 0


if __name__ == '__main__':
    raise SystemExit(main())
