"""Sweeps: thousands of runs of a base preset with some of its numbers varied (docs/sweeps.md).

`load_sweep` reads a sweep file (`spec`), `sweep` runs it here or on a Dask
cluster (`runner`, `local`, `cluster`), chunk by chunk (`plan`), into an output
folder (`results`). The kernels it runs are `octarm_app.kernels.batch`.
"""

from .runner import ResumeError, run_sweep, sweep
from .spec import SweepError, SweepSpec, load_sweep, parse_sweep, sweep_dir, sweep_names

__all__ = [
    "ResumeError",
    "SweepError",
    "SweepSpec",
    "load_sweep",
    "parse_sweep",
    "run_sweep",
    "sweep",
    "sweep_dir",
    "sweep_names",
]
