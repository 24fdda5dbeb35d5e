# Copyright 2026 The ihpe_ros authors. Licensed under the Apache License, Version 2.0.
"""Labelled frames whose file is not there, as the dataset readers skip them.

The public archives list some frames they do not hold (ICVL's ``Training/labels.txt``); like the
public loaders, the readers skip them. :class:`MissingFiles` logs the first few by name and then
the count, and turns "none of them is there" (the wrong folder) into a clear error.
"""

from __future__ import annotations

import logging
from collections.abc import Callable
from pathlib import Path

from ihpe_ros.errors import DatasetFormatError

__all__ = ['MissingFiles']


class MissingFiles:
    """Counter of the labelled files a reader did not find.

    Parameters
    ----------
    log : logging.Logger
        The reader's logger.
    what : str
        Appended to each missing file's name, e.g. ``'listed in labels.txt but not found'``.
    named : int
        How many missing files are logged by name; the rest are only counted.
    """

    def __init__(self, log: logging.Logger, what: str, named: int = 5) -> None:
        self.log, self.what, self.named = log, what, named
        self.count = 0

    def add(self, path: Path) -> None:
        """One more missing file."""
        self.count += 1
        if self.count <= self.named:
            self.log.warning('%s: %s; skipped', path, self.what)

    def finish(self, any_found: bool, none_found: Callable[[int], str],
               summary: Callable[[int], str]) -> None:
        """At the end of a reading, if files were missing: raise ``DatasetFormatError`` with
        ``none_found(count)`` when no file was found at all, else log ``summary(count)``."""
        if not self.count:
            return
        if not any_found:
            raise DatasetFormatError(none_found(self.count))
        self.log.warning('%s', summary(self.count))
