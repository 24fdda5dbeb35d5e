# Copyright 2026 The ihpe_ros authors. Licensed under the Apache License, Version 2.0.
"""Dataset formats: MSRA15, ICVL and NYU readers (streaming) and writers, and joint files.

Every reader yields :class:`ihpe_ros.frames.LabelledFrame` objects with joints in mm in the camera
optical frame; dataset conventions that differ are converted in the reader, nowhere else.
"""

from ihpe_ros.datasets.icvl import IcvlWriter, iter_icvl
from ihpe_ros.datasets.msra import MsraWriter, iter_msra
from ihpe_ros.datasets.nyu import NyuWriter, iter_nyu
from ihpe_ros.datasets.results import (
    ResultFileWriter,
    load_joints_file,
    read_result_file,
    read_uvd_labels,
    write_result_file,
    write_uvd_labels,
)

__all__ = [
    'IcvlWriter',
    'MsraWriter',
    'NyuWriter',
    'ResultFileWriter',
    'iter_icvl',
    'iter_msra',
    'iter_nyu',
    'load_joints_file',
    'read_result_file',
    'read_uvd_labels',
    'write_result_file',
    'write_uvd_labels',
]
