"""Matplotlib figures for reports, rendered off-screen to PNG."""

from __future__ import annotations

from pathlib import Path
from typing import Any


def new_figure(rows: int, width_in: float = 8.0, row_height_in: float = 2.6) -> tuple[Any, list[Any]]:
    """A figure with `rows` stacked axes sharing x."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(rows, 1, figsize=(width_in, row_height_in * rows), sharex=True, squeeze=False)
    for ax in axes[:, 0]:
        ax.grid(True, alpha=0.3)
    return fig, list(axes[:, 0])


def save(fig: Any, path: Path) -> Path:
    import matplotlib.pyplot as plt

    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path
