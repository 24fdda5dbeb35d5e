# Copyright 2026 The ihpe_ros authors. Licensed under the Apache License, Version 2.0.
"""ihpe_ros.resources finds models/ and msg_samples/ from a checkout, a pip install and colcon.

The pip and colcon tests build a copy of the package in tmp_path (marked ``build``); the colcon
one needs colcon-core, colcon-ros and colcon-python-setup-py (``.ci/run`` installs them).
"""

from __future__ import annotations

import importlib.util
import os
import shutil
import subprocess
import sys
import sysconfig
from pathlib import Path

import pytest

from ihpe_ros import resources
from ihpe_ros.errors import IhpeError, ModelFileError

ROOT = Path(__file__).resolve().parents[1]
#: What a clone holds that the package build needs (tests/CI stay out of the copy).
BUILD_INPUTS = ('setup.py', 'setup.cfg', 'package.xml', 'resource', 'ihpe_ros', 'launch',
                'config', 'models', 'msg_samples')
#: Probe files added to the copy, to see them come out of the install unchanged.
PROBES = {
    'models/probe/probe.npz': 'model probe',
    'msg_samples/probe/metadata.yaml': 'bag probe',
    'msg_samples/probe.groundtruth.csv': 'gt probe',
}

CHECK = """
import json, sys
import ihpe_ros
from ihpe_ros import resources
found = resources.locate_share()
print(json.dumps({
    'module': ihpe_ros.__file__,
    'how': found and found.how,
    'share': found and str(found.path),
    'models': str(resources.models_dir()),
    'samples': str(resources.samples_dir()),
}))
"""


def _copy_package(dest: Path) -> Path:
    ignore = shutil.ignore_patterns('__pycache__', '*.pyc', '*.egg-info', 'build')
    dest.mkdir(parents=True)
    for name in BUILD_INPUTS:
        source = ROOT / name
        if source.is_dir():
            shutil.copytree(source, dest / name, ignore=ignore)
        elif source.exists():
            shutil.copy2(source, dest / name)
    for rel, text in PROBES.items():
        (dest / rel).parent.mkdir(parents=True, exist_ok=True)
        (dest / rel).write_text(text)
    return dest


def _clean_env(**extra: str) -> dict[str, str]:
    env = {k: v for k, v in os.environ.items()
           if k not in ('PYTHONPATH', 'AMENT_PREFIX_PATH', resources.MODELS_ENV,
                        resources.SAMPLES_ENV) and not k.startswith('COLCON')}
    env.update(extra)
    return env


def _check(cmd: list[str], cwd: Path, env: dict[str, str]) -> dict:
    import json

    done = subprocess.run(cmd, cwd=cwd, env=env, capture_output=True, text=True, timeout=120,
                          stdin=subprocess.DEVNULL)
    assert done.returncode == 0, done.stdout + done.stderr
    return json.loads(done.stdout.strip().splitlines()[-1])


def _assert_probes(share: Path) -> None:
    for rel, text in PROBES.items():
        assert (share / rel).read_text() == text


# --- source checkout ---------------------------------------------------------------------------

def test_source_checkout_uses_the_repository_folders(monkeypatch):
    monkeypatch.delenv(resources.MODELS_ENV, raising=False)
    monkeypatch.delenv(resources.SAMPLES_ENV, raising=False)
    found = resources.locate_share()
    assert found == resources.ShareLocation(ROOT, 'source')
    assert resources.share_dir() == ROOT
    assert resources.models_dir() == ROOT / 'models'
    assert resources.samples_dir() == ROOT / 'msg_samples'
    assert resources.models_dir().is_dir()
    assert resources.samples_dir().is_dir()


def test_environment_overrides(monkeypatch, tmp_path):
    (tmp_path / 'm').mkdir()
    (tmp_path / 's').mkdir()
    monkeypatch.setenv(resources.MODELS_ENV, str(tmp_path / 'm'))
    monkeypatch.setenv(resources.SAMPLES_ENV, str(tmp_path / 's'))
    assert resources.models_dir() == tmp_path / 'm'
    assert resources.samples_dir() == tmp_path / 's'
    monkeypatch.setenv(resources.MODELS_ENV, str(tmp_path / 'missing'))
    with pytest.raises(ModelFileError, match='IHPE_ROS_MODELS must name an existing folder'):
        resources.models_dir()
    monkeypatch.setenv(resources.SAMPLES_ENV, str(tmp_path / 'missing'))
    with pytest.raises(IhpeError, match='IHPE_ROS_SAMPLES must name an existing folder'):
        resources.samples_dir()


# --- the lookup order, on fake install trees ---------------------------------------------------

def _fake_prefix(prefix: Path, *, marker: bool = True) -> Path:
    """A prefix with share/ihpe_ros/package.xml (+ the ament marker); returns its package dir."""
    share = prefix / 'share' / 'ihpe_ros'
    (share / 'models').mkdir(parents=True)
    (share / 'package.xml').write_text('<package format="3"><name>ihpe_ros</name></package>')
    if marker:
        index = prefix / 'share' / 'ament_index' / 'resource_index' / 'packages'
        index.mkdir(parents=True)
        (index / 'ihpe_ros').write_text('')
    package = prefix / 'lib' / 'python3.12' / 'site-packages' / 'ihpe_ros'
    package.mkdir(parents=True)
    return package


@pytest.fixture
def installed(monkeypatch):
    """Pretend this module runs from an install: no source checkout, no ament_index_python."""
    monkeypatch.setattr(resources, '_source_root', lambda: None)
    monkeypatch.setattr(resources, '_metadata_share', lambda: None)
    monkeypatch.delenv('AMENT_PREFIX_PATH', raising=False)
    monkeypatch.delenv(resources.MODELS_ENV, raising=False)
    monkeypatch.setitem(sys.modules, 'ament_index_python', None)  # import fails: walk the path

    def place(package_dir: Path) -> None:
        monkeypatch.setattr(resources, '_package_dir', lambda: package_dir)

    return place


def test_ament_prefix_path_is_walked_like_ros2_run(installed, monkeypatch, tmp_path):
    package = _fake_prefix(tmp_path / 'ws' / 'install' / 'ihpe_ros')
    installed(package)
    other = tmp_path / 'other'
    other.mkdir()
    monkeypatch.setenv('AMENT_PREFIX_PATH', os.pathsep.join(
        [str(other), str(tmp_path / 'ws' / 'install' / 'ihpe_ros'), '']))
    found = resources.locate_share()
    assert found.how == 'ament'
    assert found.path == tmp_path / 'ws' / 'install' / 'ihpe_ros' / 'share' / 'ihpe_ros'
    assert resources.models_dir() == found.path / 'models'


def test_ament_index_of_a_package_elsewhere_when_this_copy_has_no_share(
        installed, monkeypatch, tmp_path):
    _fake_prefix(tmp_path / 'opt')
    loose = tmp_path / 'loose' / 'ihpe_ros'
    loose.mkdir(parents=True)
    installed(loose)
    monkeypatch.setenv('AMENT_PREFIX_PATH', str(tmp_path / 'opt'))
    assert resources.locate_share() == resources.ShareLocation(
        tmp_path / 'opt' / 'share' / 'ihpe_ros', 'ament')


def test_own_prefix_wins_over_an_indexed_copy_elsewhere(installed, monkeypatch, tmp_path):
    _fake_prefix(tmp_path / 'ros_ws')
    installed(_fake_prefix(tmp_path / 'venv', marker=False))
    monkeypatch.setenv('AMENT_PREFIX_PATH', str(tmp_path / 'ros_ws'))
    assert resources.locate_share() == resources.ShareLocation(
        tmp_path / 'venv' / 'share' / 'ihpe_ros', 'prefix')


def test_nothing_found_is_a_clear_error(installed, tmp_path):
    loose = tmp_path / 'loose' / 'ihpe_ros'
    loose.mkdir(parents=True)
    installed(loose)
    assert resources.locate_share() is None
    assert resources.share_dir() is None
    with pytest.raises(ModelFileError, match='cannot find the models/ folder .*IHPE_ROS_MODELS'):
        resources.models_dir()
    with pytest.raises(IhpeError, match='cannot find the msg_samples/ folder'):
        resources.samples_dir()


# --- a real non-editable pip install -----------------------------------------------------------

@pytest.mark.build
def test_pip_install_ships_models_and_samples(tmp_path):
    pytest.importorskip('setuptools', reason='building the wheel needs setuptools (and wheel)')
    pytest.importorskip('pip', reason='installing the wheel needs pip')
    if importlib.util.find_spec('wheel') is None and not _setuptools_has_bdist_wheel():
        pytest.skip('setuptools < 70.1 needs the wheel package to build a wheel')
    src = _copy_package(tmp_path / 'src')
    pip = [sys.executable, '-m', 'pip', '--disable-pip-version-check', '--no-input', '-q']
    env = _clean_env(PIP_NO_INDEX='1')
    subprocess.run(pip + ['wheel', '--no-deps', '--no-build-isolation', '-w',
                          str(tmp_path / 'wheel'), str(src)],
                   check=True, env=env, cwd=tmp_path, timeout=300, stdin=subprocess.DEVNULL)
    (wheel,) = (tmp_path / 'wheel').glob('ihpe_ros-*.whl')
    prefix = tmp_path / 'prefix'
    installed = _installed_here()
    # --ignore-installed: into the prefix only; without it pip first uninstalls the package from
    # the environment running the tests (the README's .venv loses its ihpe-ros).
    subprocess.run(pip + ['install', '--no-deps', '--ignore-installed', '--prefix', str(prefix),
                          str(wheel)],
                   check=True, env=env, cwd=tmp_path, timeout=300, stdin=subprocess.DEVNULL)
    assert _installed_here() == installed, 'the test changed the environment running it'
    purelib = Path(sysconfig.get_path('purelib', vars={'base': str(prefix)}))
    result = _check([sys.executable, '-c', CHECK], tmp_path,
                    _clean_env(PYTHONPATH=str(purelib)))
    share = prefix / 'share' / 'ihpe_ros'
    assert Path(result['module']).is_relative_to(purelib)
    assert result['how'] == 'prefix'
    assert Path(result['share']) == share
    assert Path(result['models']) == share / 'models'
    assert Path(result['samples']) == share / 'msg_samples'
    _assert_probes(share)
    # setup.cfg's [install] install_scripts is for colcon only: pip puts the tool on PATH.
    scripts = Path(sysconfig.get_path('scripts', vars={'base': str(prefix)}))
    assert (scripts / 'ihpe-ros').is_file()
    assert not (prefix / 'lib' / 'ihpe_ros').exists()


def _installed_here() -> str | None:
    """Where this interpreter's environment has ihpe_ros installed, or None."""
    import importlib.metadata

    try:
        return str(importlib.metadata.distribution('ihpe_ros').locate_file(''))
    except importlib.metadata.PackageNotFoundError:
        return None


def _setuptools_has_bdist_wheel() -> bool:
    return importlib.util.find_spec('setuptools.command.bdist_wheel') is not None


# --- a real colcon build ------------------------------------------------------------------------

def _colcon_missing() -> str | None:
    for module in ('colcon_core', 'colcon_ros', 'colcon_python_setup_py'):
        if importlib.util.find_spec(module) is None:
            return (f'{module} is not installed: pip install -r requirements-colcon.txt '
                    '(.ci/run does)')
    return None


@pytest.mark.build
def test_colcon_install_is_found_through_the_ament_index(tmp_path):
    reason = _colcon_missing()
    if reason:
        pytest.skip(reason)
    ws = tmp_path / 'ws'
    _copy_package(ws / 'src' / 'ihpe_ros')
    colcon = [sys.executable, '-c', 'import sys; from colcon_core.command import main; '
              'sys.exit(main())']
    env = _clean_env(COLCON_HOME=str(tmp_path / 'colcon_home'))
    done = subprocess.run(colcon + ['build'], cwd=ws,
                          env=env, capture_output=True, text=True, timeout=600,
                          stdin=subprocess.DEVNULL)
    assert done.returncode == 0, done.stdout[-4000:] + done.stderr[-4000:]
    prefix = ws / 'install' / 'ihpe_ros'
    for rel in ('lib/ihpe_ros/tracker', 'lib/ihpe_ros/gestures', 'lib/ihpe_ros/ihpe-ros',
                'share/ament_index/resource_index/packages/ihpe_ros', 'share/ihpe_ros/package.xml',
                'share/ihpe_ros/launch', 'share/ihpe_ros/config', 'share/ihpe_ros/models'):
        assert (prefix / rel).exists(), rel
    _assert_probes(prefix / 'share' / 'ihpe_ros')
    # As a user would: source the workspace, then run from another folder.
    (tmp_path / 'check.py').write_text(CHECK)
    script = f'. "{ws}/install/setup.sh" && exec "{sys.executable}" "{tmp_path}/check.py"'
    result = _check(['sh', '-c', script], tmp_path, env)
    assert Path(result['module']).is_relative_to(prefix)
    assert result['how'] == 'ament'
    assert Path(result['share']) == prefix / 'share' / 'ihpe_ros'
    assert Path(result['models']) == prefix / 'share' / 'ihpe_ros' / 'models'
    from test_package import assert_clear_rclpy_message, real_rclpy_installed

    if not real_rclpy_installed():

        script = f'. "{ws}/install/setup.sh" && exec "{prefix}/lib/ihpe_ros/tracker"'
        done = subprocess.run(['sh', '-c', script], cwd=tmp_path, env=env, capture_output=True,
                              text=True, timeout=120, stdin=subprocess.DEVNULL)
        assert_clear_rclpy_message(done)
