"""Matplotlib charts for the HTML report, returned as base64 PNG so the page stays self-contained.

Figures are made with ``matplotlib.figure.Figure`` and the Agg canvas directly (no pyplot), so
no global state or GUI backend is touched and charts can be drawn from any thread or worker.
"""

from __future__ import annotations

import base64
import io

import numpy as np

from leaderboards.aggregate import Leaderboard

DPI = 100


def _png(fig) -> str:
    from matplotlib.backends.backend_agg import FigureCanvasAgg

    FigureCanvasAgg(fig)
    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=DPI, bbox_inches="tight")
    return base64.b64encode(buf.getvalue()).decode("ascii")


def bar_chart_png(board: Leaderboard, metric: str) -> str | None:
    """Bars of the overall mean per method, ± std error bars over seeds (none for one seed); None
    when no method has a value."""
    from matplotlib.figure import Figure

    meta = board.meta(metric)
    cells = [board.overall.get((m, metric)) for m in board.methods]
    if not any(c is not None and c.mean is not None for c in cells):
        return None
    means = np.array([np.nan if c is None or c.mean is None else c.mean for c in cells])
    stds = np.array([0.0 if c is None or c.std is None else c.std for c in cells])
    fig = Figure(figsize=(max(3.5, 0.9 * len(board.methods) + 1.5), 3.0))
    ax = fig.add_subplot()
    x = np.arange(len(board.methods))
    # An error bar only where there is a spread to show: one seed has none.
    spread = [c is not None and c.n > 1 for c in cells]
    yerr = np.where(spread, stds, np.nan) if any(spread) else None
    ax.bar(x, np.nan_to_num(means), yerr=yerr, capsize=3 if any(spread) else 0, color="#4c72b0")
    for xi, m in zip(x, means):
        if np.isnan(m):
            ax.text(xi, 0, "n/a", ha="center", va="bottom", fontsize=8)
    ax.set_xticks(x, board.methods, rotation=20, ha="right", fontsize=8)
    ax.set_ylabel(f"{metric} ({meta.unit})" if meta.unit else metric)
    ax.set_title(f"{metric} {meta.arrow}  (mean over {len(board.common_tasks)} common tasks)", fontsize=9)
    return _png(fig)


def heatmap_png(board: Leaderboard, metric: str) -> str | None:
    """Task x method heat map of the per-task means, green = better; None when nothing to show."""
    from matplotlib.figure import Figure

    meta = board.meta(metric)
    grid = np.full((len(board.tasks), len(board.methods)), np.nan)
    for i, task in enumerate(board.tasks):
        for j, method in enumerate(board.methods):
            cell = board.per_task.get((method, task, metric))
            if cell is not None and cell.mean is not None:
                grid[i, j] = cell.mean
    if np.all(np.isnan(grid)):
        return None
    fig = Figure(figsize=(max(3.5, 1.1 * len(board.methods) + 2.0), 0.45 * len(board.tasks) + 1.6))
    ax = fig.add_subplot()
    cmap = "RdYlGn" if meta.higher_is_better else "RdYlGn_r"
    image = ax.imshow(np.ma.masked_invalid(grid), cmap=cmap, aspect="auto")
    for i in range(grid.shape[0]):
        for j in range(grid.shape[1]):
            text = "n/a" if np.isnan(grid[i, j]) else f"{grid[i, j]:.3g}"
            ax.text(j, i, text, ha="center", va="center", fontsize=7, bbox={"facecolor": "white", "alpha": 0.7, "linewidth": 0, "pad": 1})
    ax.set_xticks(np.arange(len(board.methods)), board.methods, rotation=20, ha="right", fontsize=8)
    ax.set_yticks(np.arange(len(board.tasks)), board.tasks, fontsize=8)
    ax.set_title(f"{metric} {meta.arrow} per task ({meta.unit})", fontsize=9)
    fig.colorbar(image, ax=ax)
    return _png(fig)
