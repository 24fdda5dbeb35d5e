# Copyright 2026 The ihpe_ros authors. Licensed under the Apache License, Version 2.0.
"""Subcommands of the ``ihpe-ros`` tool: one module each (``HELP``, ``add_arguments``, ``run``).

A command module imports only the standard library at module level, so that ``ihpe-ros --help``
stays fast; heavy imports happen inside ``run``.
"""
