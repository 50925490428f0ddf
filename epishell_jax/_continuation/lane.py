"""`Lane`: the state of one branch inside the batched continuation driver (plain numpy,
so that a driver pickles into a checkpoint)."""

from __future__ import annotations

import dataclasses
from typing import Literal

import numpy as np

from .._results import RESULTS

#: the kernels' integer result codes the driver compares against
OK = int(RESULTS.successful._value)
INVALID = int(RESULTS.invalid_shape._value)

#: what a lane's next kernel call does: converge its first point from the sphere, step
#: along the branch, re-converge its point after its nodes moved, or converge the first
#: point off a branch point (`switch_branch`)
Phase = Literal["init", "step", "remesh", "switch"]

#: why a branch stopped (None while it runs): `_results.BRANCH_STOPS`
Stop = Literal["reached", "neck", "self_contact", "newton_failed", "max_steps", "max_folds"]


@dataclasses.dataclass
class Lane:
    """One branch of the batch.

    - `u` (N + 1,): the shooting unknowns and the control parameter of the last point;
      `tau`: the unit tangent there; `ds`: the next step length; `natural`: stepping in
      the control parameter (True) or in arclength.
    - `rows`: accepted points (dicts of `Branch` row fields); `events`: located events.
    - `search`: an event search in progress (bisection state), else None; its points
      may take more RK4 steps than the lane's (`point_steps`).
    - `steps`, `nodes`: this lane's RK4 steps per segment and shooting node positions;
      `dense`: the dense states of the last point (for moving nodes), `saved`: the point
      to return to if a remesh fails; `moves`: node moves since the last step.
    - `final`: the end value was reached and the last step is being taken; `land`: the
      corrector crossed the end value that its predictor stopped short of, so the next
      step goes onto it from the last accepted point; `fallback`:
      a failed init retried from `solve_steady`; `small_failures`: corrector failures
      at the smallest steps (they trigger more segments); `rejected`: rejected attempts
      by cause; `awaiting_segments`: the lane's point missed rtol on the finest steps,
      and it sits out the kernel calls until the segments have doubled; `row_pending`:
      that point was its first, which becomes its first row once re-converged there.
    """

    u: np.ndarray
    tau: np.ndarray
    ds: float
    steps: int
    nodes: np.ndarray
    phase: Phase = "init"
    natural: bool = True
    stop: Stop | None = None
    rows: list = dataclasses.field(default_factory=list)
    events: list = dataclasses.field(default_factory=list)
    search: dict | None = None
    final: bool = False
    land: bool = False
    fallback: bool = False
    dense: np.ndarray | None = None
    saved: dict | None = None
    moves: int = 0
    small_failures: int = 0
    rejected: dict = dataclasses.field(default_factory=dict)
    awaiting_segments: bool = False
    row_pending: bool = False

    @property
    def point_steps(self) -> int:
        """The RK4 steps of the lane's next point: its `steps`, or more for the points of
        an event search that asked for finer ones (its "steps"; the lane's own steps,
        shared with the other lanes of the batch, stay as they are)."""
        sr = self.search
        return max(self.steps, sr.get("steps", 0)) if sr is not None else self.steps

    def update(self, **fields) -> None:
        """Set several fields at once (only existing ones: a typo is an error)."""
        for k, v in fields.items():
            if k not in _FIELDS:
                raise AttributeError(f"Lane has no field {k!r}")
            setattr(self, k, v)


_FIELDS = frozenset(f.name for f in dataclasses.fields(Lane))
