"""A measured run as the fit sees it: `Record` (times, q, inputs), its input schedule and its noise level.

The record's times are its own: missing samples and uneven steps are kept as
they are, and the simulator is sampled at exactly those times. They are
shifted so that the first sample is t = 0, where the fitted model starts
(docs/fit.md, "The data").

Inputs come from the file's ``tau1 .. tau6`` columns, held from each sample to
the next (zero-order hold: what a digital controller's output does), or from
the base preset's schedule.
"""

from __future__ import annotations

import os
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from ..core.params import ArmParams
from ..core.schedule import Schedule, Segment
from ..core.trajectory import Trajectory
from ..io.run_csv import RunFileError, read_run


class FitInputError(ValueError):
    """Bad input to a fit (file, key, bound, option): the message names it and what is allowed."""


@dataclass(frozen=True, eq=False)
class Record:
    """A measured run: t (m,) [s] from 0, q (m, 6) [m x3, 1/m x3], tau (m, 6) or None, its name."""

    t: np.ndarray
    q: np.ndarray
    tau: np.ndarray | None
    source: str
    t_offset: float  # the file's time of the first sample [s] (subtracted from every time)

    def __len__(self) -> int:
        return int(self.t.shape[0])


def read_record(data: str | os.PathLike | bytes | Trajectory, params: ArmParams, name: str = "") -> Record:
    """The record in a CSV file (path or bytes, this project's or any with t, d1 .. k3), or a Trajectory.

    ``params`` gives min_length for the file's checks. Raises `FitInputError`.
    """
    if isinstance(data, Trajectory):
        traj, source = data, name or str(data.info.get("source", "trajectory"))
        has_tau = data.info.get("inputs", "from the file") == "from the file"
    else:
        if isinstance(data, bytes):
            raw, source = data, name or "data"
        else:
            source = str(data)
            try:
                raw = Path(data).read_bytes()
            except OSError as exc:
                raise FitInputError(f"{source}: cannot read ({exc.strerror or exc})") from None
        try:
            traj = read_run(raw, source, params)
        except RunFileError as exc:
            raise FitInputError(str(exc)) from None
        has_tau = traj.info.get("inputs") == "from the file"
    if len(traj) < 3:
        raise FitInputError(f"{source}: {len(traj)} samples; a fit needs at least 3")
    t = np.asarray(traj.t, dtype=float)
    return Record(
        t=t - t[0],
        q=np.ascontiguousarray(traj.q, dtype=float),
        tau=np.ascontiguousarray(traj.tau, dtype=float) if has_tau else None,
        source=source,
        t_offset=float(t[0]),
    )


def held_schedule(t: np.ndarray, tau: np.ndarray) -> Schedule:
    """The inputs tau (m, 6) sampled at t (m,), each held from its sample to the next (the last for ever).

    Runs of equal samples become one segment, so a step input costs two
    segments, not one per sample (each segment is evaluated at every
    right-hand side); a zero input has none.
    """
    channels = []
    for j in range(tau.shape[1]):
        x = tau[:, j]
        starts = np.flatnonzero(np.r_[True, x[1:] != x[:-1]])  # where the held value changes
        ends = np.r_[t[starts[1:]], np.inf]
        channels.append(
            tuple(
                Segment("constant", float(x[i]), start=float(t[i]), end=float(end))
                for i, end in zip(starts, ends)
                if x[i] != 0.0
            )
        )
    return Schedule(tuple(channels))


def estimate_noise(t: np.ndarray, q: np.ndarray) -> np.ndarray:
    """The noise level of each coordinate of q (m, 6) sampled at t, pooled per group [m x3, 1/m x3].

    Each inner sample minus the straight line through its neighbours is, for a
    signal smooth on the scale of the sampling, white noise e_i - (1 - a) e_(i-1)
    - a e_(i+1) of variance sigma^2 (1 + a^2 + (1 - a)^2), a = (t_i - t_(i-1)) /
    (t_(i+1) - t_(i-1)); sigma is taken from the median absolute value of
    these differences (robust to a few outliers and jumps), pooled over the
    three lengths and over the three curvatures (docs/fit.md, "Weights").
    """
    a = ((t[1:-1] - t[:-2]) / (t[2:] - t[:-2]))[:, None]
    detail = q[1:-1] - (1.0 - a) * q[:-2] - a * q[2:]
    normalized = detail / np.sqrt(1.0 + a**2 + (1.0 - a) ** 2)
    sigma = np.empty(6)
    for group in (slice(0, 3), slice(3, 6)):
        mad = np.median(np.abs(normalized[:, group]))
        sigma[group] = 1.482602218505602 * mad  # the MAD of a normal variable is 0.6745 sigma
    return sigma
