"""Figures of a run: the learning curve, and the value table with the greedy policy."""

from __future__ import annotations

import io
from collections.abc import Sequence
from pathlib import Path

import matplotlib

matplotlib.use("Agg")  # no screen: draw to files
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from sb3_cv_rl.atomic_write import write_bytes_atomic  # noqa: E402

ARROWS = {0: (-1, 0), 1: (0, 1), 2: (1, 0), 3: (0, -1)}  # FrozenLake's order, (dx, dy) on screen


def _save(figure: plt.Figure, path: str | Path) -> Path:
    buffer = io.BytesIO()
    figure.savefig(buffer, format="png", dpi=110)
    plt.close(figure)
    return write_bytes_atomic(path, buffer.getvalue())


def rolling_mean(values: Sequence[float], window: int) -> np.ndarray:
    """Mean of the last ``window`` values at each point (fewer at the start)."""
    array = np.asarray(values, dtype=float)
    if array.size == 0:
        return array
    cumulative = np.cumsum(np.insert(array, 0, 0.0))
    counts = np.minimum(np.arange(1, array.size + 1), window)
    return (cumulative[1:] - cumulative[np.arange(array.size) + 1 - counts]) / counts


def learning_curve(
    timesteps: Sequence[float], returns: Sequence[float], path: str | Path, title: str, window: int | None = None,
    route_completion: Sequence[float] | None = None, collision: Sequence[float] | None = None,
) -> Path:
    """Episode return against timesteps, each episode a faint dot, with a rolling mean; with
    ``route_completion`` and ``collision`` (one value per episode, as the driving world
    reports them) a second panel shows their rolling means over training."""
    driving = route_completion is not None and collision is not None and 0 < len(route_completion) == len(returns)
    figure, axes = plt.subplots(2 if driving else 1, 1, figsize=(7, 6.5 if driving else 4), sharex=True,
                                squeeze=False)
    axis = axes[0, 0]
    window = window or max(1, min(100, len(returns) // 10))
    if len(returns):
        axis.plot(timesteps, returns, ".", color="tab:blue", alpha=0.15, markersize=3, label="episode return")
        axis.plot(timesteps, rolling_mean(returns, window), color="tab:blue", linewidth=2,
                  label=f"rolling mean ({window} episodes)")
        axis.legend(loc="best")
    else:
        axis.text(0.5, 0.5, "no episode finished", ha="center", va="center", transform=axis.transAxes)
    axis.set_ylabel("episode return")
    axis.set_title(title)
    axis.grid(alpha=0.3)
    if driving:
        assert route_completion is not None and collision is not None
        lower = axes[1, 0]
        lower.plot(timesteps, rolling_mean(route_completion, window), color="tab:green", linewidth=2,
                   label="route completion")
        lower.plot(timesteps, rolling_mean(collision, window), color="tab:red", linewidth=2,
                   label="collision rate")
        lower.set_ylim(-0.02, 1.02)
        lower.set_ylabel(f"rolling mean ({window} episodes)")
        lower.legend(loc="best")
        lower.grid(alpha=0.3)
    axes[-1, 0].set_xlabel("timesteps")
    figure.tight_layout()
    return _save(figure, path)


def value_policy_map(q_table: np.ndarray, desc: np.ndarray, path: str | Path, title: str) -> Path:
    """The map with each cell coloured by max Q, its value written, and the greedy arrow.

    Goals, holes and walls are labelled instead of given an arrow.
    """
    desc = np.asarray(desc)
    rows, cols = desc.shape
    values = np.asarray(q_table).max(axis=1).reshape(rows, cols)
    greedy = np.asarray(q_table).argmax(axis=1).reshape(rows, cols)
    figure, axis = plt.subplots(figsize=(1.2 * cols + 1.5, 1.2 * rows + 0.8))
    image = axis.imshow(values, cmap="viridis")
    figure.colorbar(image, ax=axis, fraction=0.046, pad=0.04, label="max Q")
    for row in range(rows):
        for col in range(cols):
            cell = desc[row, col].decode() if isinstance(desc[row, col], bytes) else str(desc[row, col])
            if cell in "GH#":
                axis.text(col, row, {"G": "goal", "H": "hole", "#": "wall"}[cell], ha="center", va="center",
                          color="white", fontsize=9, fontweight="bold")
                continue
            dx, dy = ARROWS[int(greedy[row, col])]
            axis.arrow(col - 0.22 * dx, row - 0.22 * dy, 0.3 * dx, 0.3 * dy, head_width=0.12,
                       color="white", length_includes_head=True)
            axis.text(col, row + 0.36, f"{values[row, col]:.2f}", ha="center", va="center", color="white", fontsize=8)
    axis.set_xticks(range(cols))
    axis.set_yticks(range(rows))
    axis.set_title(title)
    figure.tight_layout()
    return _save(figure, path)
