# Copyright 2026 The ihpe_ros authors. Licensed under the Apache License, Version 2.0.
"""The CI script and the requirement files it installs stay consistent with each other."""

from __future__ import annotations

import re
import shutil
import subprocess
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
CI = ROOT / '.ci' / 'run'

JAZZY_PINS = {
    'numpy': '1.26.4',
    'opencv-python-headless': '4.6.0.66',
    'scikit-learn': '1.4.1.post1',
    'scipy': '1.11.4',
}


def _requirements(name: str) -> dict[str, str]:
    """Requirement name -> version spec ('' when unpinned) of a requirements file."""
    found = {}
    for line in (ROOT / name).read_text(encoding='utf-8').splitlines():
        line = line.split('#', 1)[0].strip()
        if line:
            match = re.fullmatch(r'([A-Za-z0-9_.\-]+)\s*(.*)', line)
            assert match, f'{name}: cannot read {line!r}'
            found[match.group(1).lower().replace('_', '-')] = match.group(2)
    return found


def test_ci_script_is_strict_bash():
    text = CI.read_text(encoding='utf-8')
    assert text.startswith('#!/usr/bin/env bash\n')
    assert '\nset -euo pipefail\n' in text
    bash = shutil.which('bash')
    if bash is None:
        pytest.skip('no bash here')
    done = subprocess.run([bash, '-n', str(CI)], capture_output=True, text=True, timeout=30)
    assert done.returncode == 0, done.stderr


def test_ci_runs_the_readme_test_command_and_every_leg():
    text = CI.read_text(encoding='utf-8')
    assert 'TEST_CMD=(python -m pytest -q test)' in text
    for leg in ('newest', 'jazzy', 'colcon', 'lint'):
        assert f'leg_{leg}()' in text
    assert 'rc -eq 5' in text  # pytest's "no tests collected" is a failure
    assert '--return-code-on-test-failure' in text


def test_ci_installs_only_existing_requirement_files():
    text = CI.read_text(encoding='utf-8')
    names = set(re.findall(r'requirements[\w-]*\.txt', text))
    assert names == {'requirements.txt', 'requirements-jazzy.txt', 'requirements-colcon.txt'}
    for name in names:
        assert (ROOT / name).is_file(), name


def test_jazzy_requirements_pin_ubuntu_noble_versions():
    pins = _requirements('requirements-jazzy.txt')
    for name, version in JAZZY_PINS.items():
        assert pins[name] == f'=={version}', name
    for name in ('rosbags', 'pytest', 'hypothesis', 'matplotlib', 'catkin-pkg'):
        assert name in pins, name


def test_newest_requirements_are_unpinned_and_complete():
    newest = _requirements('requirements.txt')
    assert set(JAZZY_PINS) | {'rosbags', 'pytest', 'hypothesis', 'matplotlib'} <= set(newest)
    assert all(spec == '' for spec in newest.values()), newest


def test_colcon_requirements_keep_setuptools_below_80():
    colcon = _requirements('requirements-colcon.txt')
    assert {'colcon-core', 'colcon-ros', 'colcon-python-setup-py'} <= set(colcon)
    assert colcon['setuptools'] == '<80'
