"""The ranking figure: one row per condition, best on top, with its 95 % interval."""

from __future__ import annotations

import os
import tempfile
from pathlib import Path

import numpy as np


def _save_atomic(fig, path: Path, fmt: str) -> None:  # noqa: ANN001
    fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", dir=path.parent)
    os.close(fd)
    try:
        fig.savefig(tmp, format=fmt, bbox_inches="tight")
        os.replace(tmp, path)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise


def plot_ranking(ranking: list[dict], xlabel: str, title: str, out_dir: Path) -> list[Path]:
    """Write ``ranking.png`` and ``ranking.svg`` (matplotlib, Agg; atomic writes).

    Args:
        ranking: conditions best first, ``{"condition", "strength", "low", "high"}`` (None for
            missing values).
        xlabel: what the strength axis measures.
        title: the figure title.
        out_dir: the folder to write to.

    Returns:
        The two paths written.
    """
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    names = [r["condition"] for r in ranking]
    nan = float("nan")
    value = np.array([nan if r["strength"] is None else r["strength"] for r in ranking])
    low = np.array([nan if r["low"] is None else r["low"] for r in ranking])
    high = np.array([nan if r["high"] is None else r["high"] for r in ranking])
    y = np.arange(len(names))[::-1]
    fig = Figure(figsize=(6.0, 0.5 * len(names) + 1.2))
    FigureCanvasAgg(fig)
    ax = fig.add_subplot(1, 1, 1)
    err = np.stack([np.nan_to_num(value - low), np.nan_to_num(high - value)])
    ax.errorbar(value, y, xerr=err, fmt="o", color="tab:blue", ecolor="tab:gray", capsize=4)
    ax.set_yticks(y, names)
    ax.set_xlabel(xlabel)
    ax.set_title(title)
    ax.grid(axis="x", alpha=0.3)
    ax.set_ylim(-0.7, len(names) - 0.3)
    out_dir.mkdir(parents=True, exist_ok=True)
    paths = [out_dir / "ranking.png", out_dir / "ranking.svg"]
    _save_atomic(fig, paths[0], "png")
    _save_atomic(fig, paths[1], "svg")
    return paths
