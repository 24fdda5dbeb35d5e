# Copyright 2026 The ihpe_ros authors. Licensed under the Apache License, Version 2.0.
"""Build script for both colcon (ament_python) and pip.

One source of truth for the shipped data: the repository's top-level ``launch/``, ``config/``,
``models/`` and ``msg_samples/``. They are installed as ``data_files`` under ``share/ihpe_ros/``
with their subfolders kept, which gives the same layout in every install:

* colcon: ``install/ihpe_ros/share/ihpe_ros/...`` (found through the ament index);
* ``pip install .``: the wheel carries them in its ``.data/data/`` part, which pip installs to
  ``<prefix>/share/ihpe_ros/...`` next to ``<prefix>/lib/pythonX.Y/site-packages/ihpe_ros``;
* source checkout: the repository root itself has this layout.

:mod:`ihpe_ros.resources` finds them in each case. ``setup.cfg`` puts the console scripts in
``lib/ihpe_ros/`` for ``ros2 run``; pip ignores that (it writes the scripts of a wheel into its
own ``bin/``), so ``ihpe-ros`` is on ``PATH`` for pip users.
"""

import os

from setuptools import find_packages, setup

package_name = 'ihpe_ros'
here = os.path.dirname(os.path.abspath(__file__))

#: Folders installed recursively under share/ihpe_ros/, subfolders kept.
SHARED_FOLDERS = ('launch', 'config', 'models', 'msg_samples')


def _ignored(name: str) -> bool:
    return name.startswith('.') or name == '__pycache__' or name.endswith(('.pyc', '.pyo'))


def shared_tree(folder: str) -> list[tuple[str, list[str]]]:
    """``data_files`` entries for every file below ``folder``, each in its own subfolder.

    The folder itself always gets an entry (possibly with no files), so that colcon creates
    ``share/ihpe_ros/<folder>`` even while it is empty.
    """
    entries = [(f'share/{package_name}/{folder}', [])]
    root = os.path.join(here, folder)
    for dirpath, dirnames, filenames in os.walk(root):
        dirnames[:] = sorted(d for d in dirnames if not _ignored(d))
        rel = os.path.relpath(dirpath, here).replace(os.sep, '/')
        files = sorted(f'{rel}/{name}' for name in filenames if not _ignored(name))
        if rel == folder:
            entries[0] = (entries[0][0], files)
        elif files:
            entries.append((f'share/{package_name}/{rel}', files))
    return entries


data_files = [
    ('share/ament_index/resource_index/packages', [f'resource/{package_name}']),
    (f'share/{package_name}', ['package.xml']),
]
for _folder in SHARED_FOLDERS:
    data_files += shared_tree(_folder)

setup(
    name=package_name,
    version='0.1.0',
    packages=find_packages(include=[package_name, f'{package_name}.*']),
    data_files=data_files,
    install_requires=['numpy', 'opencv-python-headless', 'scikit-learn', 'rosbags'],
    extras_require={
        'plot': ['matplotlib'],
        'test': ['pytest', 'hypothesis', 'matplotlib'],
    },
    zip_safe=False,
    maintainer='ihpe_ros authors',
    maintainer_email='ihpe-ros@example.org',
    description='Interactive hand pose estimation (IHPE) from depth images for ROS 2.',
    license='Apache-2.0',
    python_requires='>=3.10',
    entry_points={
        'console_scripts': [
            'tracker = ihpe_ros.ros.tracker_node:main',
            'gestures = ihpe_ros.ros.gestures_node:main',
            'ihpe-ros = ihpe_ros.cli:main',
        ],
    },
)
