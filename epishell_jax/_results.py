"""Result codes: an extension of `optimistix.RESULTS` (one source for the messages)."""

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
