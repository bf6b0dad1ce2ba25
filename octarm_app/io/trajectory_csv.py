"""The trajectory CSV format and its JSON sidecar (README, "CSV format").

One header row of plain column names, then one row per sample, every number
written with 17 significant digits so that float64 values round-trip exactly.
Both files are written to a temporary file in the target folder and renamed
into place, so an interrupted write never leaves a partial file under the
requested name.
"""

from __future__ import annotations

import datetime as _dt
import io
import json
import os
import tempfile
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

if TYPE_CHECKING:
    from ..simulate import Trajectory

FORMAT_VERSION = 1
STATE = ("d1", "d2", "d3", "k1", "k2", "k3")
COLUMNS = (
    ("t",)
    + STATE
    + tuple(f"{s}_dot" for s in STATE)
    + tuple(f"tau{i}" for i in range(1, 7))
    + ("tip_x", "tip_z", "tip_angle", "kinetic_energy", "potential_energy")
)
UNITS = dict(
    {"t": "s"},
    **{s: "m" for s in STATE[:3]},
    **{s: "1/m" for s in STATE[3:]},
    **{f"{s}_dot": "m/s" for s in STATE[:3]},
    **{f"{s}_dot": "1/(m s)" for s in STATE[3:]},
    **{f"tau{i}": "N" for i in (1, 2, 3)},
    **{f"tau{i}": "N m^2" for i in (4, 5, 6)},
    tip_x="m",
    tip_z="m",
    tip_angle="rad",
    kinetic_energy="J",
    potential_energy="J",
)


def trajectory_table(traj: Trajectory) -> np.ndarray:
    """The CSV's numbers as an (n, len(COLUMNS)) array."""
    return np.column_stack(
        [traj.t, traj.q, traj.qd, traj.tau, traj.tip, traj.kinetic_energy, traj.potential_energy]
    )


def csv_bytes(traj: Trajectory) -> bytes:
    """The whole CSV file as bytes (what the browser download sends)."""
    buf = io.StringIO()
    np.savetxt(buf, trajectory_table(traj), fmt="%.17g", delimiter=",", header=",".join(COLUMNS), comments="")
    return buf.getvalue().encode()


def run_metadata(traj: Trajectory) -> dict:
    """What the sidecar JSON records: enough to reproduce the run."""
    from .. import __version__

    return {
        "format": "octarm_app trajectory",
        "format_version": FORMAT_VERSION,
        "package_version": __version__,
        "created": _dt.datetime.now(_dt.timezone.utc).isoformat(timespec="seconds"),
        "params": traj.params.to_dict(),
        "q0": traj.q[0].tolist() if len(traj) else None,
        "qd0": traj.qd[0].tolist() if len(traj) else None,
        "integrator": {k: v for k, v in traj.info.items() if k != "schedule"},
        "schedule": traj.info.get("schedule"),
        "samples": len(traj),
        "columns": [{"name": c, "unit": UNITS[c]} for c in COLUMNS],
    }


def sidecar_path(csv_path: str | Path) -> Path:
    """out.csv -> out.json (next to it)."""
    return Path(csv_path).with_suffix(".json")


def _umask() -> int:
    mask = os.umask(0)
    os.umask(mask)
    return mask


def atomic_write_files(files: dict[Path, bytes]) -> None:
    """Write several files so that an interruption leaves none of them half-written.

    Every file goes to a temporary file in its target folder first; only when
    all are complete are they renamed into place, in the order given.
    """
    temps: list[tuple[str, Path]] = []
    try:
        for path, data in files.items():
            fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".part", dir=path.parent)
            temps.append((tmp, path))
            with os.fdopen(fd, "wb") as f:
                os.fchmod(f.fileno(), 0o666 & ~_umask())  # mkstemp makes 0600; give the usual mode
                f.write(data)
                f.flush()
                os.fsync(f.fileno())
        for tmp, path in temps:
            os.replace(tmp, path)
    except BaseException:
        for tmp, _ in temps:
            try:
                os.unlink(tmp)
            except FileNotFoundError:  # already renamed into place
                pass
        raise


def atomic_write_bytes(path: str | Path, data: bytes) -> Path:
    """Write data to path through a temporary file in the same folder and a rename."""
    path = Path(path)
    atomic_write_files({path: data})
    return path


def write_trajectory(traj: Trajectory, path: str | Path, metadata: bool = True) -> Path:
    """Write the CSV and (unless metadata is False) its sidecar JSON; returns the CSV path.

    Both are complete on disk before either replaces an existing file, so an
    interrupted write leaves the previous pair (or nothing) in place.
    """
    path = Path(path)
    files = {path: csv_bytes(traj)}
    if metadata:
        files[sidecar_path(path)] = json.dumps(run_metadata(traj), indent=2).encode()
    atomic_write_files(files)
    return path


def read_trajectory_csv(path: str | Path) -> dict[str, np.ndarray]:
    """Columns of a trajectory CSV by name (float64 arrays)."""
    data = np.genfromtxt(path, delimiter=",", names=True)
    data = np.atleast_1d(data)
    return {name: np.asarray(data[name], dtype=float) for name in data.dtype.names}
