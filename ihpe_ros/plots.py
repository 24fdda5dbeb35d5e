# Copyright 2026 The ihpe_ros authors. Licensed under the Apache License, Version 2.0.
"""PNG figures of evaluation summaries (the paper's Figs. 2-4 and the threshold curve).

matplotlib is imported inside each function (Agg backend), so the package runs without it.
Every function takes ``named_summaries``: a dict of method name -> :func:`ihpe_ros.evaluation.
summarize` output, plotted side by side in dict order.
"""

from __future__ import annotations

import math
from pathlib import Path

from ihpe_ros.joints import FINGER_NAMES, JointLayout

__all__ = ['plot_per_finger', 'plot_per_joint_errors', 'plot_threshold_curves']


def _pyplot():
    try:
        import matplotlib
    except ImportError as err:
        from ihpe_ros.errors import IhpeError

        raise IhpeError('plots need matplotlib: pip install matplotlib') from err
    matplotlib.use('Agg', force=True)
    import matplotlib.pyplot as plt

    return plt


def _values(values) -> list[float]:
    return [math.nan if v is None else float(v) for v in values]


def _bars(ax, named: dict[str, list[float]], labels: list[str], ylabel: str) -> None:
    n = max(1, len(named))
    width = 0.8 / n
    for i, (name, values) in enumerate(named.items()):
        xs = [k + (i - (n - 1) / 2) * width for k in range(len(labels))]
        ax.bar(xs, _values(values), width=width, label=name)
    ax.set_xticks(range(len(labels)))
    ax.set_xticklabels(labels, rotation=60 if len(labels) > 6 else 0, ha='right'
                       if len(labels) > 6 else 'center', fontsize=8)
    ax.set_ylabel(ylabel)
    ax.grid(axis='y', alpha=0.3)
    if len(named) > 1:
        ax.legend()


def plot_per_joint_errors(named_summaries: dict[str, dict], layout: JointLayout,
                          path: str | Path, title: str = 'Mean 3D error per joint') -> Path:
    """Bars of each joint's mean error, methods side by side (like the paper's Fig. 2).

    The last group, ``mean``, is the error over all joints. Returns the PNG path.
    """
    plt = _pyplot()
    labels = list(layout.joint_names) + ['mean']
    named = {name: list(s['per_joint_mm']) + [s['mean_mm']]
             for name, s in named_summaries.items()}
    fig, ax = plt.subplots(figsize=(min(14.0, max(6.0, 0.3 * len(labels) * len(named) + 2)), 4.5))
    _bars(ax, named, labels, 'mean 3D error (mm)')
    ax.set_title(title)
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)
    return Path(path)


def plot_threshold_curves(named_summaries: dict[str, dict], path: str | Path,
                          title: str = 'Frames with every joint within distance') -> Path:
    """Fraction of frames whose worst joint error is below a threshold (0-80 mm), one line per
    method. Returns the PNG path."""
    plt = _pyplot()
    fig, ax = plt.subplots(figsize=(6, 4))
    for name, s in named_summaries.items():
        curve = s['threshold_curve']
        ax.plot(curve['thresholds_mm'], [100 * v for v in _values(curve['fraction'])],
                label=name)
    ax.set_xlabel('maximum allowed distance to ground truth (mm)')
    ax.set_ylabel('frames with all joints within distance (%)')
    ax.set_xlim(0, 80)
    ax.set_ylim(0, 100)
    ax.grid(alpha=0.3)
    ax.legend()
    ax.set_title(title)
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)
    return Path(path)


def plot_per_finger(named_summaries: dict[str, dict], path: str | Path, stretched: bool = False,
                    title: str | None = None) -> Path:
    """Per-finger errors: fingers (left) and fingertips (right), methods side by side.

    With ``stretched=False`` the *all fingers* / *all fingertips* errors (the paper's Fig. 3);
    with ``stretched=True`` the *stretching-out* ones (Fig. 4), which need summaries computed with
    stretched flags. The last group, ``mean``, is the five fingers' average. Returns the PNG path.
    """
    from ihpe_ros.errors import IhpeError

    prefix = 'stretched_' if stretched else ''
    keys = (f'{prefix}per_finger_mm', f'{prefix}per_fingertip_mm')
    means = ((f'{prefix}fingers_mm', f'{prefix}fingertips_mm') if stretched
             else ('all_fingers_mm', 'all_fingertips_mm'))
    for name, s in named_summaries.items():
        if keys[0] not in s:
            raise IhpeError(f'summary {name!r} has no {keys[0]} (no stretched-finger labels)')
    plt = _pyplot()
    labels = list(FINGER_NAMES) + ['mean']
    kind = 'stretching-out ' if stretched else 'all '
    fig, axes = plt.subplots(1, 2, figsize=(11, 4))
    for ax, key, mean_key, what in zip(axes, keys, means, ('fingers', 'fingertips')):
        named = {n: list(s[key]) + [s[mean_key]] for n, s in named_summaries.items()}
        _bars(ax, named, labels, 'mean 3D error (mm)')
        ax.set_title(f'{kind}{what} error')
    if title:
        fig.suptitle(title)
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)
    return Path(path)
