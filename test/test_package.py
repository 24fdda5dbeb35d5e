# Copyright 2026 The ihpe_ros authors. Licensed under the Apache License, Version 2.0.
"""The ROS 2 package metadata: package.xml, setup.py, setup.cfg, the ament marker, entry points."""

from __future__ import annotations

import configparser
import importlib.util
import os
import re
import runpy
import shutil
import subprocess
import sys
from pathlib import Path
from unittest import mock

import pytest

import ihpe_ros

ROOT = Path(__file__).resolve().parents[1]

EXEC_DEPENDS = {
    'rclpy', 'rcl_interfaces', 'builtin_interfaces', 'sensor_msgs', 'geometry_msgs',
    'visualization_msgs', 'std_msgs', 'diagnostic_msgs',
    'python3-numpy', 'python3-opencv', 'python3-sklearn',
}
# Only pytest: ruff is the linter (ament_copyright would reject the one-line licence header).
TEST_DEPENDS = {'python3-pytest', 'python3-hypothesis'}
SCRIPTS = {
    'tracker': 'ihpe_ros.ros.tracker_node:main',
    'gestures': 'ihpe_ros.ros.gestures_node:main',
    'ihpe-ros': 'ihpe_ros.cli:main',
}


def _run_setup(folder: Path) -> dict:
    """The keyword arguments that ``folder/setup.py`` passes to ``setuptools.setup``."""
    setuptools = pytest.importorskip('setuptools', reason='setuptools builds the package')
    captured = {}
    cwd = os.getcwd()
    os.chdir(folder)
    try:
        with mock.patch.object(setuptools, 'setup', lambda **kwargs: captured.update(kwargs)):
            runpy.run_path(str(folder / 'setup.py'), run_name='__main__')
    finally:
        os.chdir(cwd)
    return captured


def _data_files(kwargs: dict) -> dict[str, list[str]]:
    return {dest: list(files) for dest, files in kwargs['data_files']}


def test_package_xml_is_valid_format_3():
    catkin_pkg = pytest.importorskip('catkin_pkg.package', reason='pip install catkin_pkg')
    package = catkin_pkg.parse_package(str(ROOT / 'package.xml'))
    package.validate()
    assert package.package_format == 3
    assert package.name == 'ihpe_ros'
    assert package.get_build_type() == 'ament_python'
    assert package.version == ihpe_ros.__version__
    assert EXEC_DEPENDS <= {dep.name for dep in package.exec_depends}
    assert TEST_DEPENDS <= {dep.name for dep in package.test_depends}


def test_package_xml_has_no_pip_only_dependency():
    # rosbags is pip-only: a rosdep key for it would run pip against the system Python.
    text = (ROOT / 'package.xml').read_text(encoding='utf-8')
    assert not re.search(r'<(exec_|build_|test_)?depend>\s*(python3-)?rosbags', text)


def test_setup_version_and_entry_points_match_the_package():
    kwargs = _run_setup(ROOT)
    assert kwargs['name'] == 'ihpe_ros'
    assert kwargs['version'] == ihpe_ros.__version__
    scripts = {}
    for line in kwargs['entry_points']['console_scripts']:
        name, _, target = (part.strip() for part in line.partition('='))
        scripts[name] = target
    assert scripts == SCRIPTS


def test_setup_installs_the_ament_marker_and_package_xml():
    files = _data_files(_run_setup(ROOT))
    assert files['share/ament_index/resource_index/packages'] == ['resource/ihpe_ros']
    assert files['share/ihpe_ros'] == ['package.xml']
    assert (ROOT / 'resource' / 'ihpe_ros').is_file()
    for folder in ('launch', 'config', 'models', 'msg_samples'):
        assert f'share/ihpe_ros/{folder}' in files


def test_setup_installs_shared_folders_recursively(tmp_path):
    for name in ('setup.py', 'setup.cfg', 'package.xml'):
        shutil.copy(ROOT / name, tmp_path / name)
    layout = {
        'msg_samples/click/metadata.yaml': 'm',
        'msg_samples/click/click_0.mcap': 'b',
        'msg_samples/click.groundtruth.csv': 'g',
        'msg_samples/sample_predictions/a.txt': 'p',
        'msg_samples/sample_predictions/__pycache__/x.pyc': 'ignored',
        'models/baseline/forest.npz': 'f',
        'models/manifest.json': 'j',
        'models/.gitkeep': 'ignored',
        'launch/tracker.launch.py': 'l',
        'config/tracker.yaml': 'c',
    }
    for rel, text in layout.items():
        (tmp_path / rel).parent.mkdir(parents=True, exist_ok=True)
        (tmp_path / rel).write_text(text)
    (tmp_path / 'ihpe_ros').mkdir()
    (tmp_path / 'ihpe_ros' / '__init__.py').write_text('')
    files = _data_files(_run_setup(tmp_path))
    assert files['share/ihpe_ros/msg_samples'] == ['msg_samples/click.groundtruth.csv']
    assert files['share/ihpe_ros/msg_samples/click'] == [
        'msg_samples/click/click_0.mcap', 'msg_samples/click/metadata.yaml']
    assert files['share/ihpe_ros/msg_samples/sample_predictions'] == [
        'msg_samples/sample_predictions/a.txt']
    assert files['share/ihpe_ros/models'] == ['models/manifest.json']
    assert files['share/ihpe_ros/models/baseline'] == ['models/baseline/forest.npz']
    assert files['share/ihpe_ros/launch'] == ['launch/tracker.launch.py']
    assert files['share/ihpe_ros/config'] == ['config/tracker.yaml']
    installed = [f for group in files.values() for f in group]
    assert not any('__pycache__' in f or '.gitkeep' in f for f in installed)


def test_setup_cfg_puts_ros_executables_in_lib_ihpe_ros():
    config = configparser.ConfigParser(interpolation=None)
    config.read(ROOT / 'setup.cfg')
    assert config['install']['install_scripts'] == '$base/lib/ihpe_ros'
    assert config['develop']['script_dir'] == '$base/lib/ihpe_ros'


def test_python_m_ihpe_ros_runs_the_cli():
    done = subprocess.run(
        [sys.executable, '-m', 'ihpe_ros', '--version'], cwd=ROOT, capture_output=True,
        text=True, timeout=60, stdin=subprocess.DEVNULL)
    assert done.returncode == 0, done.stderr
    assert done.stdout.strip() == f'ihpe-ros {ihpe_ros.__version__}'


def real_rclpy_installed() -> bool:
    """True when a real rclpy (not a test stand-in under test/) is importable."""
    spec = importlib.util.find_spec('rclpy')
    return spec is not None and ROOT / 'test' not in Path(spec.origin or '').parents


def assert_clear_rclpy_message(done: subprocess.CompletedProcess) -> None:
    """The contract of a ROS executable started without rclpy: one clear line, exit non-zero."""
    output = (done.stdout + done.stderr).strip()
    assert done.returncode != 0, output
    assert 'Traceback' not in output, output
    lines = [line for line in output.splitlines() if line.strip()]
    assert len(lines) == 1, output
    assert 'rclpy' in lines[0], output
    assert 'source /opt/ros/jazzy/setup.bash' in lines[0], output


@pytest.mark.parametrize('module', ['tracker_node', 'gestures_node'])
def test_ros_node_without_rclpy_prints_one_clear_line(module):
    if real_rclpy_installed():
        pytest.skip('rclpy is importable here: the missing-rclpy message cannot be shown')
    code = f'from ihpe_ros.ros.{module} import main; main()'
    done = subprocess.run(
        [sys.executable, '-c', code], cwd=ROOT, capture_output=True, text=True, timeout=60,
        stdin=subprocess.DEVNULL)
    assert_clear_rclpy_message(done)


def _readme_train_commands():
    """The ``ihpe-ros train KIND ...`` commands of the first two code blocks of the README's
    Train section (the one command, then its four steps), as argv lists."""
    import shlex

    text = (ROOT / 'README.md').read_text(encoding='utf-8')
    section = text.split('\n## Train\n', 1)[1].split('\n## ', 1)[0]
    blocks = section.split('```bash\n')[1:3]
    joined = ' '.join(b.split('```', 1)[0] for b in blocks).replace('\\\n', ' ')
    return [shlex.split(command) for command in joined.split('ihpe-ros train ')[1:]]


def _without_jobs(argv):
    i = argv.index('--jobs') if '--jobs' in argv else None
    return argv if i is None else argv[:i] + argv[i + 2:]


def test_train_shipped_runs_the_readme_steps_in_order(monkeypatch, tmp_path):
    from ihpe_ros.cli import main
    from ihpe_ros.commands import train

    commands = _readme_train_commands()
    assert commands[0] == ['shipped', '--out', 'my_models/', '--jobs', '2']
    steps = commands[1:]
    assert [sorted(_without_jobs(a)) for a in steps] == [
        sorted(_without_jobs(a)) for a in train.shipped_steps('models/')]
    ran = []

    def fake(kind, code=0):
        def trainer(args):
            ran.append((kind, args.out, getattr(args, 'models', None), args.seed, args.jobs))
            commands.append(train._command_of(args))     # what the manifest will record
            return code
        return trainer

    commands = []

    for kind in ('baseline', 'voting', 'fingers', 'names'):
        monkeypatch.setattr(train, f'_train_{kind}', fake(kind))
    out = str(tmp_path / 'set')
    assert main(['train', 'shipped', '--out', out, '--jobs', '2']) == 0
    assert ran == [('baseline', out, None, 0, 2), ('voting', out, None, 1, 2),
                   ('fingers', out, out, 2, 2), ('names', out, out, 3, 2)]
    import shlex
    assert commands == ['ihpe-ros train ' + shlex.join(step)
                        for step in train.shipped_steps(out, 2)]
    ran.clear()
    monkeypatch.setattr(train, '_train_voting', fake('voting', code=1))
    assert main(['train', 'shipped', '--out', out]) == 1
    assert [r[0] for r in ran] == ['baseline', 'voting']        # stops at the failed step
