"""Result codes (an extension of `optimistix.RESULTS`, one source for the messages) and
the one vocabulary of stop reasons of branches and trajectories."""

from __future__ import annotations

import optimistix as optx


class RESULTS(optx.RESULTS):  # pyright: ignore
    line_search_failed = (
        "Newton's damping could not find a step that decreases the residual: the guess is "
        "too far from a solution, or no steady state exists for these parameters."
    )
    tolerance_not_met = (
        "The error estimate exceeds rtol on the finest mesh allowed (increase "
        "max_steps_per_segment or segments)."
    )
    invalid_shape = (
        "The solution left the domain of the shape equations (x <= 0 inside the interval "
        "or a non-monotone reference arclength)."
    )


class SolverError(RuntimeError):
    """Raised by single solves with throw=True when the result is not successful."""


#: why a branch (`Branch.stop_reason`, `Diagram.stop_reasons`) or a trajectory
#: (`Trajectory.stop_reason`) stopped: one vocabulary for both
STOP_REASONS = {
    "reached": "the control parameter reached `to` (branch)",
    "t_end": "the time reached `t_end` (trajectory)",
    "relaxed": "the shape stopped moving: max |v_n| below `relax_tol` (trajectory)",
    "neck": "a neck closed: its radius fell below `neck_stop` / `neck_threshold`",
    "self_contact": "the meridian touched itself",
    "max_steps": "the step budget ran out",
    "max_folds": "the branch made `max_folds` folds (branch)",
    "newton_failed": "the corrector did not converge even at the smallest step (branch)",
    "failed": "a time step failed: the velocity problem has no solution (trajectory)",
    "chunk_failed": "the lane's chunk of a chunked run raised (its error in `Diagram.chunks`)",
}
#: the stop reasons a branch can have
BRANCH_STOPS = ("reached", "neck", "self_contact", "newton_failed", "max_steps", "max_folds")
#: the stop reason of the lanes of a chunk that raised (a chunked diagram's empty branches)
CHUNK_STOPS = ("chunk_failed",)
#: the stop reasons a trajectory can have
TRAJECTORY_STOPS = ("t_end", "relaxed", "neck", "self_contact", "max_steps", "failed")
