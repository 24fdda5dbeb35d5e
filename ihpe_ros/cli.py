# Copyright 2026 The ihpe_ros authors. Licensed under the Apache License, Version 2.0.
"""The ``ihpe-ros`` command-line tool: dispatches to the modules in :mod:`ihpe_ros.commands`."""

from __future__ import annotations

import argparse
import importlib
import shlex
import sys

from ihpe_ros import __version__
from ihpe_ros.errors import IhpeError

__all__ = ['main']

#: Subcommand name -> module under ihpe_ros.commands, in the order ``--help`` lists them.
COMMANDS = ('synth', 'train', 'track', 'evaluate', 'replay', 'bench', 'convert')


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog='ihpe-ros', description='Interactive hand pose estimation from depth images.')
    parser.add_argument('--version', action='version', version=f'%(prog)s {__version__}')
    subparsers = parser.add_subparsers(dest='command', metavar='COMMAND')
    for name in COMMANDS:
        module = importlib.import_module(f'ihpe_ros.commands.{name}')
        sub = subparsers.add_parser(name, help=module.HELP, description=module.HELP)
        module.add_arguments(sub)
        sub.set_defaults(run=module.run)
    return parser


def main(argv: list[str] | None = None) -> int:
    """Run ``ihpe-ros`` with ``argv`` (default: ``sys.argv[1:]``); return the exit code."""
    parser = build_parser()
    args = parser.parse_args(argv)
    if args.command is None:
        parser.print_help()
        return 2
    # What the models' manifests record as their command (quoted as a shell would need).
    args.command_line = 'ihpe-ros ' + shlex.join(sys.argv[1:] if argv is None else argv)
    try:
        return int(args.run(args) or 0)
    except IhpeError as err:
        print(f'ihpe-ros {args.command}: error: {err}', file=sys.stderr)
        return 1
    except OSError as err:
        # A file the command reads or writes: a missing folder, a folder where a file should
        # be, a full disk. (Named when the error does not name it: a full disk's does not.)
        text = str(err)
        if err.filename is not None and str(err.filename) not in text:
            text = f'{err.filename}: {text}'
        print(f'ihpe-ros {args.command}: error: {text}', file=sys.stderr)
        return 1
    except KeyboardInterrupt:
        print(f'ihpe-ros {args.command}: interrupted', file=sys.stderr)
        return 130


if __name__ == '__main__':
    sys.exit(main())
