"""A figure written as a PNG, whole or not at all, and closed: what every figure of the package ends with."""

from __future__ import annotations

from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt

from ..files import atomic_write

__all__ = ["save_figure"]


def save_figure(fig, path: Path) -> Path:
    """Write ``fig`` as a PNG (atomically) and close it."""
    try:
        return atomic_write(path, lambda tmp: fig.savefig(tmp, dpi=110, bbox_inches="tight", format="png"))
    finally:
        plt.close(fig)
