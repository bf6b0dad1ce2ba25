"""Which integrator the live engine's next tick runs: DP5(4) or Rodas4, by measured cost.

The explicit Dormand-Prince 5(4) (`kernels.integrators.dp54_advance`) is the
cheaper one while the arm is not stiff (about 6 right-hand sides per step,
and long steps at the presets); Rodas4 (`kernels.implicit.ros_advance`, about
19 per step, a Jacobian included) wins by orders of magnitude once the arm is
stiff (short sections, strong damping, contact), where DP5(4)'s stable step
falls to microseconds. The cost of a tick is counted, not timed: right-hand
side evaluations per simulated second, the same on a loaded machine.

The method in use is measured at every tick. The other one is tried for one
tick (a probe) when its last measurement is older than `PROBE_SECONDS` of
simulated time (doubling while the probes keep losing, up to
`MAX_PROBE_SECONDS`), or at once when the method in use has become `CHANGED`
times costlier than when the other was last measured (a parameter change, a
section shortening). A probe's step budget is what the method in use spent on
as long a tick, so a losing probe costs no more than the tick it replaces
(the tick then ends early, and the next one carries on). The engine switches
when the other method is cheaper by `SWITCH_MARGIN`.
"""

from __future__ import annotations

import math
import threading

ADAPTIVE = "adaptive"
IMPLICIT = "implicit"
RHS_PER_STEP = {ADAPTIVE: 6.0, IMPLICIT: 19.0}  # right-hand sides per step, about
PROBE_SECONDS = 0.5  # [s] simulated between probes of the method not in use, to begin with
MAX_PROBE_SECONDS = 8.0
CHANGED = 3.0
SWITCH_MARGIN = 0.8
# Set while `warmup.warm_up_implicit` compiles Rodas4 (a first start, after the arm is live): until it
# is clear every tick runs DP5(4), rather than stall the engine on the compiler.
IMPLICIT_COMPILING = threading.Event()


class IntegratorChoice:
    """The live engine's integrator and the costs measured; one per `LiveState`, new at each reset."""

    fixed: str | None = None  # a method to run always, no probes (benchmarks compare the two)

    def __init__(self) -> None:
        self.current = ADAPTIVE if self.fixed is None else self.fixed
        self.cost: dict[str, float] = {ADAPTIVE: math.nan, IMPLICIT: math.nan}  # RHS per simulated s
        self.measured_at: dict[str, float] = {ADAPTIVE: -math.inf, IMPLICIT: -math.inf}  # [s]
        self.cost_at_probe = math.nan  # the method in use's cost when the other was last measured
        self.interval = PROBE_SECONDS
        self.steps = {ADAPTIVE: 0, IMPLICIT: 0}  # accepted steps taken by each, since the reset

    @staticmethod
    def other(method: str) -> str:
        return IMPLICIT if method == ADAPTIVE else ADAPTIVE

    def pick(self, t: float, seconds: float) -> tuple[str, int | None]:
        """(method, step budget or None for the tick's own) for a tick of ``seconds`` from time t [s]."""
        if self.fixed is not None:
            return self.current, None
        if IMPLICIT_COMPILING.is_set():
            return ADAPTIVE, None
        other = self.other(self.current)
        mine = self.cost[self.current]
        if math.isnan(mine):
            return self.current, None
        stale = t - self.measured_at[other] >= self.interval
        changed = not math.isnan(self.cost_at_probe) and mine > CHANGED * self.cost_at_probe
        if not (stale or changed or math.isnan(self.cost[other])):
            return self.current, None
        if changed:
            self.interval = PROBE_SECONDS
        if not math.isfinite(mine):
            return other, None
        return other, max(10, math.ceil(mine * seconds / RHS_PER_STEP[other]))

    def update(self, method: str, rhs: int, steps: int, advanced: float, t: float) -> None:
        """A tick of ``method`` advanced ``advanced`` [s] to time t [s] with ``rhs`` right-hand sides."""
        self.steps[method] += steps
        if advanced <= 0.0 and method == self.current:
            return  # a tick that stopped at once (a fault, a pause) measures nothing
        cost = rhs / advanced if advanced > 0.0 else math.inf
        self.cost[method] = cost
        self.measured_at[method] = t
        if method == self.current:
            return
        # a probe: switch if it won, else probe less often
        mine = self.cost[self.current]
        self.cost_at_probe = mine
        if cost < SWITCH_MARGIN * mine:
            self.current = method
            self.cost_at_probe = cost
            self.interval = PROBE_SECONDS
        else:
            self.interval = min(2.0 * self.interval, MAX_PROBE_SECONDS)
