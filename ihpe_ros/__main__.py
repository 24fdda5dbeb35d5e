# Copyright 2026 The ihpe_ros authors. Licensed under the Apache License, Version 2.0.
"""``python -m ihpe_ros``: the same as the ``ihpe-ros`` tool, for installs without it on PATH."""

import sys

from ihpe_ros.cli import main

if __name__ == '__main__':
    sys.exit(main())
