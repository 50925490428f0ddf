"""Options of the continuation (validated by `continue_branch` / `phase_diagram`)."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .._steady.defaults import default_steps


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


def initial_steps(kind, opts: Options, sv: np.ndarray) -> int:
    """RK4 steps per segment a branch starts with (refined where a point misses rtol):
    `solve_steady`'s first mesh for the rows' rtol (extrapolated rows: 8 for the
    benchmark scenes at rtol 1e-6, 16 for nematic ones); RK4 rows start at 32."""
    if not opts.extrapolate:
        return 32
    return default_steps(kind, sv, opts.segments, opts.rtol)
