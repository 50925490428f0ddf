"""Stability along a branch: the spectrum of every row (`continue_branch(...,
stability=True)`, `phase_diagram(..., stability=True)`)."""

from __future__ import annotations

import equinox as eqx
import jax.numpy as jnp
import numpy as np

from .._results import RESULTS
from .spectrum import stability

#: `n_unstable` of a row whose state could not be rebuilt (see `with_stability`)
UNKNOWN = -1


def with_stability(branch, n: int | None = None, nodes: int = 129):
    """`branch` with the per-row fields `n_unstable` (int; `UNKNOWN` where the row's
    state could not be rebuilt) and `leading_rate` (the largest real part of a growth
    rate; NaN there) filled in from `stability` of each row's state.

    A row's state is rebuilt by a Newton solve in the row's own control value
    (`Branch.state`). Next to a fold that solve's Jacobian is nearly singular: its error
    estimate for z at fixed control (through that Jacobian) may exceed rtol while the
    row itself, determined by the regular augmented system, meets it; such a converged
    state is the row's shape and is used. At a fold the solve may fail, so a row within
    rounding of a fold can come back `UNKNOWN`: the rows on both sides tell its
    stability."""
    converged = (RESULTS.successful, RESULTS.tolerance_not_met)
    count = np.full(len(branch), UNKNOWN, dtype=np.int32)
    lead = np.full(len(branch), np.nan)
    for i in range(len(branch)):
        state = branch.state(i)
        if state.result in converged:
            spec = stability(state, n=n, nodes=nodes)
            count[i], lead[i] = spec.n_unstable, spec.leading.real
    return eqx.tree_at(
        lambda b: (b.n_unstable, b.leading_rate),
        branch,
        (jnp.asarray(count), jnp.asarray(lead)),
        is_leaf=lambda x: x is None,
    )


def check_stability_request(scene, stability_flag) -> None:
    """The `stability=` argument of `continue_branch` / `phase_diagram`, checked before
    anything is computed."""
    if not isinstance(stability_flag, bool):
        raise ValueError(f"stability must be True or False, got {stability_flag!r}")
    if stability_flag and scene.kind.split:
        raise ValueError(
            "stability: the spectrum needs a smooth profile (scene.profile 'sigmoid' or "
            "'gaussian', or 'step' with la = 1)"
        )
