# Copyright 2026 The ihpe_ros authors. Licensed under the Apache License, Version 2.0.
"""ROS 2 parameter files (``--params-file``) for the offline replay, without rclpy.

``ihpe-ros replay --params-file config/tracker.yaml`` takes the ``hand_tracker`` and
``hand_gestures`` sections of the same file the nodes read, so that a replay runs with the
settings of a tuned live node. The file format is rclpy's: top-level keys are node names
(``hand_tracker``, ``/ns/hand_tracker``, ``/**/hand_tracker``, ``/**``; the namespace is not
compared), each holding ``ros__parameters``. As the nodes do (their
parameters are statically typed), a value must have its parameter's type (``1.0``, not ``1``, for
a float) and lie in its range; an unknown name is an error, not ignored.
"""

from __future__ import annotations

import fnmatch
from pathlib import Path
from typing import Any

from ihpe_ros.errors import IhpeError

__all__ = ['node_parameters', 'read_params_file']

#: Parameters every rclpy node has, not the nodes' own.
_EVERY_NODE = ('use_sim_time', 'start_type_description_service')


def read_params_file(path: str | Path) -> dict:
    """The top-level mapping of a ROS 2 parameter file; IhpeError naming the file otherwise."""
    from ruamel.yaml import YAML
    from ruamel.yaml.error import YAMLError

    try:
        text = Path(path).read_text(encoding='utf-8')
    except (OSError, UnicodeDecodeError) as err:
        raise IhpeError(f'cannot read parameter file {str(path)!r}: {err}') from err
    try:
        data = YAML(typ='safe').load(text)
    except YAMLError as err:
        raise IhpeError(f'{path}: not YAML: {err}') from err
    if not isinstance(data, dict):
        raise IhpeError(f'{path}: expected node names at the top level')
    return data


def _node_name(key: str) -> str:
    """The node name part of a parameter file's top-level key (``/**/hand_tracker`` ->
    ``hand_tracker``; may hold ``*`` wildcards, or be ``**``)."""
    return str(key).strip('/').rsplit('/', 1)[-1]


def _matches(key: str, node: str) -> bool:
    """Whether a top-level key of a parameter file applies to the node ``node``.

    The name (``*`` wildcards allowed, ``**`` any) is compared; the namespace is not (the
    replay's nodes stand for a node in whatever namespace it was run).
    """
    name = _node_name(key)
    return name == '**' or fnmatch.fnmatchcase(node, name)


def node_parameters(data: dict, node: str, declared: dict[str, tuple], path: str | Path
                    ) -> dict[str, Any]:
    """The parameters the file gives ``node``, checked against the node's declarations.

    Parameters
    ----------
    data : dict
        :func:`read_params_file`'s mapping.
    node : str
        The node's name, e.g. ``'hand_tracker'``.
    declared : dict
        Name -> ``(default, description, range or None, ...)``: the node's parameter table
        (``tracker_node.PARAMETERS``, ``gestures_node.GESTURE_PARAMETERS``).
    path : str or Path
        The file, for messages.

    Returns
    -------
    dict
        Name -> value, from every matching section in file order (later ones win, as in rclpy).

    Raises
    ------
    IhpeError
        A section without ``ros__parameters``, a name the node does not have in a section of
        its own (a wildcard section's other names are another node's), a value of another type
        than the default's or outside its range.
    """
    values: dict[str, Any] = {}
    for key, section in data.items():
        if not _matches(str(key), node):
            continue
        params = section.get('ros__parameters') if isinstance(section, dict) else None
        if not isinstance(params, dict):
            raise IhpeError(f'{path}: {key}: expected a ros__parameters mapping')
        wildcard = '*' in _node_name(key)
        for name, value in params.items():
            if name not in declared:
                if wildcard or name in _EVERY_NODE:
                    continue        # (a section for every node: another node's parameter)
                raise IhpeError(f'{path}: {key}: {node} has no parameter {name!r} (it has '
                                f'{", ".join(sorted(declared))})')
            default, _, bounds = declared[name][:3]
            if type(value) is not type(default):
                kind = {bool: 'a bool', int: 'an int', float: 'a float', str: 'a string'}.get(
                    type(default), type(default).__name__)
                raise IhpeError(f'{path}: {key}: {name} must be {kind} (like {default!r}), '
                                f'got {value!r}')
            if bounds is not None and not bounds[0] <= value <= bounds[1]:
                raise IhpeError(f'{path}: {key}: {name} = {value!r} is outside '
                                f'{bounds[0]}..{bounds[1]}')
            values[name] = value
    return values
