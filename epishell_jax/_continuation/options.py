"""Options of the continuation: the public `ContinuationOptions` (validated when made;
`continue_branch` and `phase_diagram` take them, their keywords override fields) and the
driver's `Options` (those, plus the control parameter and the resolved segments)."""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass

import numpy as np

from .._options import positive, positive_int
from .._steady.defaults import default_steps


@dataclass(frozen=True)
class ContinuationOptions:
    """How a branch is followed (`continue_branch(..., options=...)`,
    `phase_diagram(..., options=...)`; a keyword of those functions overrides a field).

    - `ds`, `ds_min`, `ds_max`: initial, smallest and largest step, in the arclength
      |du|^2 = dparam^2 + mean(dz^2) over the shooting unknowns z.
    - `max_steps`: most accepted steps. `neck_stop`: neck radius that ends a branch.
    - `rtol`: error-estimate target of every point (the mesh is refined to meet it).
    - `segments`: None (the default: adapted along the branch to the shape) or a fixed
      even number >= 4 of shooting segments.
    - `eps`: pole cut-off (fraction of the interval). `max_steps_per_segment`: the finest
      RK4 mesh allowed (a point that misses rtol there asks for more segments, while
      they may grow). `extrapolate`: Richardson-extrapolated rows (the default).
    - `natural_threshold`: natural-parameter steps until |d param / ds| falls below this,
      then pseudo-arclength. `max_iter`: corrector iterations. `grow`: step growth after
      an easy corrector. `cos_min`: the tangent turns by at most arccos(cos_min) a step.
      `max_search`: bisection steps to locate an event.
    - `max_folds`: None (no limit) or the number of folds after which a branch ends
      (stop reason "max_folds"): a branch that folds again and again (near la = 1/2 a
      chain of bubbles forms, fold after fold) then stops there instead of spending the
      whole step budget, and in a diagram no longer sets the pace of the other lanes.
    """

    ds: float = 0.2
    ds_min: float = 1e-5
    ds_max: float = 1.0
    max_steps: int = 400
    neck_stop: float = 1e-3
    rtol: float = 1e-6
    segments: int | None = None
    eps: float = 1e-5
    max_steps_per_segment: int = 256
    extrapolate: bool = True
    natural_threshold: float = 0.5
    max_iter: int = 10
    grow: float = 1.5
    cos_min: float = 0.9
    max_search: int = 40
    max_folds: int | None = None

    def __post_init__(self):
        for name in ("ds", "ds_min", "ds_max", "neck_stop", "rtol", "eps", "natural_threshold"):
            positive(name, getattr(self, name))
        if not self.ds_min <= self.ds <= self.ds_max:
            raise ValueError(
                f"need ds_min <= ds <= ds_max, got {self.ds_min}, {self.ds}, {self.ds_max}"
            )
        positive_int("max_steps", self.max_steps)
        positive_int("max_iter", self.max_iter)
        positive_int("max_search", self.max_search)
        if self.max_folds is not None:
            positive_int("max_folds", self.max_folds)
        positive_int("max_steps_per_segment", self.max_steps_per_segment, least=4)
        seg = self.segments
        if seg is not None and (
            isinstance(seg, bool) or not isinstance(seg, int) or seg < 4 or seg % 2
        ):
            raise ValueError(f"segments must be None or an even integer >= 4, got {seg!r}")
        if not isinstance(self.extrapolate, bool | np.bool_):
            raise ValueError(f"extrapolate must be a bool, got {self.extrapolate!r}")
        if not self.grow > 1:
            raise ValueError(f"grow must be > 1, got {self.grow!r}")
        if not 0 < self.cos_min < 1:
            raise ValueError(f"cos_min must be in (0, 1), got {self.cos_min!r}")

    def replace(self, **fields) -> ContinuationOptions:
        return dataclasses.replace(self, **fields)


@dataclass(frozen=True)
class Options:
    param: str
    to: float
    ds: float
    ds_min: float
    ds_max: float
    max_steps: int
    neck_stop: float
    rtol: float
    segments: int
    eps: float
    max_steps_per_segment: int
    extrapolate: bool = True
    # double the segments mid-branch when a shape needs them (`_segment_rule`), or
    # when the corrector keeps failing at small steps; False: `segments` stays
    adapt_segments: bool = False
    natural_threshold: float = 0.5  # switch to arclength once |dp/ds| falls below
    max_iter: int = 10
    grow: float = 1.5
    cos_min: float = 0.9  # largest turn of the tangent in one step
    max_search: int = 40
    max_folds: int | None = None  # end the branch at its max_folds-th fold


def initial_steps(kind, opts: Options, sv: np.ndarray) -> int:
    """RK4 steps per segment a branch starts with (refined where a point misses rtol):
    `solve_steady`'s first mesh for the rows' rtol (extrapolated rows: 8 for the
    benchmark scenes at rtol 1e-6, 16 for nematic ones); RK4 rows start at 32. Never
    more than `max_steps_per_segment`."""
    steps = 32 if not opts.extrapolate else default_steps(kind, sv, opts.segments, opts.rtol)
    return min(steps, opts.max_steps_per_segment)
