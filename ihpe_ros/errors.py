# Copyright 2026 The ihpe_ros authors. Licensed under the Apache License, Version 2.0.
"""The project's error classes: one base class, subclasses where callers must tell cases apart."""

__all__ = [
    'BagError',
    'DatasetFormatError',
    'ImageDecodeError',
    'IhpeError',
    'IntrinsicsError',
    'ModelFileError',
]


class IhpeError(Exception):
    """Base class of every error raised on purpose by ihpe_ros."""


class ImageDecodeError(IhpeError):
    """A depth image (message or file) cannot be turned into a valid depth array."""


class IntrinsicsError(IhpeError):
    """Camera intrinsics are missing, zero, NaN or otherwise unusable."""


class ModelFileError(IhpeError):
    """A model file is missing, corrupt, tampered with, or of another format version."""


class DatasetFormatError(IhpeError):
    """A dataset file does not follow the format its reader expects."""


class BagError(IhpeError):
    """A rosbag2 cannot be opened, read or written."""
