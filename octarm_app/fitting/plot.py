"""Measured against fitted, one panel per coordinate: `plot_fit` (matplotlib, the ``docs`` extra)."""

from __future__ import annotations

import importlib.util
import os

from .result import COORDINATE_UNITS, COORDINATES, FitResult

MISSING_MATPLOTLIB = 'plotting needs matplotlib: pip install "octarm_app[docs]"'


def have_matplotlib() -> bool:
    """Whether matplotlib can be imported (without importing it)."""
    return importlib.util.find_spec("matplotlib") is not None


def plot_fit(result: FitResult, path: str | os.PathLike) -> None:
    """Write a PNG of the measured q (dots) and the fitted model's (line) over time.

    Raises ModuleNotFoundError with `MISSING_MATPLOTLIB` when matplotlib is missing.
    """
    if not have_matplotlib():
        raise ModuleNotFoundError(MISSING_MATPLOTLIB)
    import matplotlib  # pyright: ignore[reportMissingImports]  # deferred: an optional dependency (docs extra)

    matplotlib.use("Agg")  # files only, no display
    import matplotlib.pyplot as plt  # pyright: ignore[reportMissingImports]  # deferred: see above

    fig, axes = plt.subplots(3, 2, figsize=(10, 7), sharex=True)
    for j, (name, unit) in enumerate(zip(COORDINATES, COORDINATE_UNITS)):
        ax = axes[j % 3, j // 3]
        ax.plot(result.t, result.measured[:, j], ".", ms=2, color="0.6", label="measured")
        ax.plot(result.t, result.fitted[:, j], "-", lw=1.2, color="C0", label="fitted")
        ax.set_ylabel(f"{name} [{unit}]")
        ax.grid(alpha=0.3)
    for ax in axes[-1]:
        ax.set_xlabel("t [s]")
    axes[0, 0].legend(loc="best", fontsize=8)
    fig.suptitle(f"fit of {', '.join(result.keys)}"[:120], fontsize=9)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
