"""The Richardson-extrapolated root of a shooting system, found from its RK4 root.

The extrapolated system has the flows E_h/2 + (E_h/2 - E_h) / 15 (steps h and h/2) in
place of the RK4 flows E_h. Its root is reached by chord iterations from the RK4 root,
with the RK4 system's factored Jacobian. The returned row comes with its dense shape
(area and volume included) and its error estimate. The estimate needs a third level of
steps (h/4).

Every evaluation of the extrapolated system (two integrations of every segment, with
the dense states) sits in one loop body. The iterations, the row's dense shape and the
residual that bounds the iteration error left all come from that one traced pair of
integrations. The steady kernel and the continuation's attempt kernel compile it once
each, instead of once per use (about 1 s of compilation per integration on a 2-core
CPU).
"""

from __future__ import annotations

import jax
import jax.numpy as jnp

#: the RK4 error estimate below which Richardson extrapolation is used (its asymptotic
#: range): above it the h and h/2 solutions are too far apart for the h^4 model
ASYMPTOTIC_ESTIMATE = 1e-3
#: the factor on the three-level error estimate (see `_local_error`)
ESTIMATE_SAFETY = 2.0
#: the most chord iterations on the extrapolated system after the first correction
CHORD_MAX = 6


def rel_max(dz, z):
    """max |dz| / (1 + |z|), inf where not finite."""
    err = jnp.max(jnp.abs(dz) / (1.0 + jnp.abs(z)))
    return jnp.where(jnp.isfinite(err), err, jnp.inf)


def _rich(a, b):
    """The Richardson extrapolation of RK4 values at steps h (a) and h/2 (b)."""
    return b + (b - a) / 15.0


def _dense_pair(prob, z, sv, mesh) -> dict:
    """The dense passes at steps h and h/2 (states at the segment grid's points, area,
    volume, end states)."""
    s, y1, a1, v1, E1 = prob.dense_pass(z, sv, mesh)
    _, y2, a2, v2, E2 = prob.dense_pass(z, sv, mesh, refined=1)
    return dict(s=s, y1=y1, a1=a1, v1=v1, E1=E1, y2=y2, a2=a2, v2=v2, E2=E2)


def _picked(pair: dict, use) -> dict:
    """The row's dense shape from a pair of passes: extrapolated where `use`, else RK4's
    at h."""
    pick = lambda h, h2: jnp.where(use, _rich(pair[h], pair[h2]), pair[h])
    return dict(s=pair["s"], y=pick("y1", "y2"), area=pick("a1", "a2"), volume=pick("v1", "v2"))


def extrapolated_root(prob, u, sv, split, solve, mesh, *, enabled, tol, max_iter) -> dict:
    """From the RK4 root `u`: the extrapolated root, its dense shape and its error.

    `split(u, sv) -> (z, sv_u)`: the shooting unknowns and the scene vector of `u`. `u`
    may carry more than the shooting unknowns, e.g. a continuation parameter. `solve(F)`
    maps a shooting residual to a correction of `u` through a factored Jacobian near the
    root. For a bordered system the correction keeps the border's row fixed.

    - `enabled` (a boolean, may be traced): extrapolate at all.
    - `tol`: the chord iterations stop once a correction is below it (in `rel_max`).
    - `max_iter`: at most that many iterations after the first correction.

    The first correction, at the RK4 root, is the RK4 solution's error estimate. The
    iterations continue while each correction is under half the last one. Only in the
    asymptotic range (RK4 estimate <= ASYMPTOTIC_ESTIMATE): elsewhere, or where
    `enabled` is false, everything returned is the RK4 root's.

    Returns a dict:
    - `u`: the row. It carries `u`'s derivative (the corrections carry none).
    - `s`, `y`, `area`, `volume`: the row's dense shape. Their derivatives are those of
      the same passes at the row.
    - `error_estimate`: of the extrapolated row, from the third level, plus twice the
      correction still left (the next chord correction). Else the RK4 estimate.
    - `seg_error` (M,), `extrapolated`.
    """
    u0 = jax.lax.stop_gradient(u)
    sv0 = jax.lax.stop_gradient(sv)

    def evaluate(v):
        z, svv = split(v, sv0)
        pair = _dense_pair(prob, z, svv, mesh)
        d = -solve(prob.algebraic(z, _rich(pair["E1"], pair["E2"]), svv))
        return pair, d

    pair0, d0 = jax.eval_shape(evaluate, u0)
    zeros = lambda t: jax.tree.map(lambda a: jnp.zeros(a.shape, a.dtype), t)

    def cond(c):
        return ~c["done"]

    def body(c):
        k, v = c["k"], c["v"]
        pair, d = evaluate(v)
        size = rel_max(d, v)
        finite = jnp.all(jnp.isfinite(d))
        first = k == 0
        seg = jnp.max(jnp.abs(pair["E1"] - pair["E2"]), axis=-1) * (16.0 / 15.0)
        use = jnp.where(first, enabled & finite & (size <= ASYMPTOTIC_ESTIMATE), c["use"])
        go = jnp.where(
            first, use, (k <= max_iter) & finite & (size > tol) & (size < 0.5 * c["size"])
        )
        return dict(
            k=k + 1,
            v=jnp.where(go, v + d, v),
            size=size,
            use=use,
            rk4_error=jnp.where(first, size, c["rk4_error"]),
            rk4_seg=jnp.where(first, seg, c["rk4_seg"]),
            pair=pair,
            d=d,
            done=~go,
        )

    init = dict(
        k=jnp.array(0),
        v=u0,
        size=jnp.array(jnp.inf),
        use=jnp.array(False),
        rk4_error=jnp.array(jnp.inf),
        rk4_seg=zeros(jax.ShapeDtypeStruct(pair0["E1"].shape[:1], pair0["E1"].dtype)),
        pair=zeros(pair0),
        d=zeros(d0),
        done=jnp.array(False),
    )
    out = jax.lax.while_loop(cond, body, init)
    v, pair, use = out["v"], out["pair"], out["use"]
    z, svv = split(v, sv0)
    # the third level, for the extrapolated flows' own error
    E4 = prob.ends(prob.starts(z, svv, mesh), z[: prob.p], svv, mesh, refined=2)
    local = _local_error(pair["E1"], pair["E2"], E4)
    du_x = solve(prob.propagate_local(z, pair["E1"], svv, local))
    # the iteration error left: the last correction, not applied (the iterations stop
    # once it is below tol or no longer halves), twice for a bound
    err_x = rel_max(jnp.abs(du_x) + 2.0 * jnp.abs(out["d"]), v)
    row = u + (v - u0)
    dense = _with_derivative(prob, split, row, sv, mesh, use, _picked(pair, use))
    return dict(
        u=row,
        **dense,
        error_estimate=jnp.where(use, err_x, out["rk4_error"]),
        seg_error=jnp.where(use, jnp.max(jnp.abs(local), axis=-1), out["rk4_seg"]),
        extrapolated=use,
    )


def _local_error(E1, E2, E4):
    """The flow error of the extrapolated flows E^x_h = rich(E_h, E_h/2), estimated with
    the third level as E^x_h - E^x_h/2 (M, n), times ESTIMATE_SAFETY.

    The extrapolated flows' leading error is O(h^5), so the third level is 32x more
    accurate and the estimate is 31/32 of the error it estimates."""
    local = _rich(E1, E2) - _rich(E2, E4)
    # Asymptotic range check, per segment and component (a safeguard): RK4's
    # differences must shrink by ~16 from h to h/2 (accepted: 8 to 32, an observed
    # order 3 to 5, or already at rounding); where they do not, the three-level
    # estimate is not trusted and is at least the RK4 error at h/2. On the test
    # scenes it does not act: there the flow estimate matched the true flow error of
    # every segment to 3 %.
    d1, d2 = jnp.abs(E1 - E2), jnp.abs(E2 - E4)
    asym = (d1 <= 1e-13 * (1.0 + jnp.abs(E1))) | ((d1 >= 8 * d2) & (d1 <= 32 * d2))
    local = jnp.where(
        asym,
        local,
        jnp.where(local < 0, -1.0, 1.0) * jnp.maximum(jnp.abs(local), d2 * (16.0 / 15.0)),
    )
    # x2: the leading-order estimate alone was measured at 0.8-1.0 of the true error
    # of the extrapolated unknowns (tests/test_error_control.py): higher-order terms
    # of either sign remain. Doubled, it bounds the error and stays within ~2x of it.
    return ESTIMATE_SAFETY * local


def _with_derivative(prob, split, u, sv, mesh, use, dense):
    """`dense` (the row's dense shape, computed in the loop from values that carry no
    derivative), with the derivative of the same passes at (u, sv). The passes are
    traced for it only where something differentiates."""

    @jax.custom_jvp
    def attach(u, sv, mesh, use, dense):
        return dense

    @attach.defjvp
    def attach_jvp(primals, tangents):
        u, sv, mesh, use, dense = primals
        du, dsv = tangents[0], tangents[1]

        def passes(u, sv):
            z, svu = split(u, sv)
            return _picked(_dense_pair(prob, z, svu, mesh), use)

        _, t = jax.jvp(passes, (u, sv), (du, dsv))
        return dense, t

    return attach(u, sv, mesh, use, dense)
