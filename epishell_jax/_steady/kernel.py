"""The jitted multiple-shooting kernel: Newton on the shooting residual, the error estimate
and the observables of the converged shape, in one compiled call per kind and mesh."""

from __future__ import annotations

import functools

import jax
import jax.numpy as jnp
import numpy as np
from jax.sharding import PartitionSpec as P

from .._discretisation.extrapolation import CHORD_MAX, extrapolated_root, rel_max
from .._discretisation.shooting import ShootingProblem
from .._model.equations import Layout
from .._model.observables import neck_radius_of, self_intersects_of
from .._model.scene import Kind
from .._results import RESULTS
from .._solver import exported as _exported
from .._solver.blocksolve import factor
from .._solver.compile import kernel_jit
from .._solver.newton import last_factor, newton_solve
from .._solver.sharding import (
    LANES,
    guarded_call,
    lane_sharding,
    lanes_mode,
    package_devices,
    padded_lanes,
    put_lanes,
    shard_lanes,
)


@functools.lru_cache(maxsize=64)
def _kernel(
    kind: Kind,
    M: int,
    n: int,
    max_steps: int,
    lanes: str | None,
    estimate: bool = True,
    full: bool = False,
    n_devices: int = 1,
):
    """The compiled steady solve of one kind on one mesh: the unknowns, result code,
    Newton steps, factored Jacobian and observables. `lanes`: None for one scene, else
    how a stacked batch runs its lanes (`lanes_mode`): "map", one lane after the other,
    or "vmap", vectorised; the lanes shard-mapped over `n_devices` devices when more
    than one.

    `full` (static: it adds three integrations, h/4 the longest): return the Richardson
    extrapolation (unknowns, dense shape, area, volume) with its own three-level error
    estimate; `extrap` (an argument, so that a kernel serves both) switches it off at run
    time. Without `full` everything is the RK4 solution's with its step-halving estimate.
    `estimate=False` (solves under tracing, which refine nothing) leaves out the error
    estimate and the extrapolation: two integrations less to compile and to run per
    derivative evaluation. `op0`, `reuse0`: a factored Jacobian to start Newton's chord
    steps with (a warm start's own last one, same mesh), and whether there is one.
    `newton_tol`: Newton's tolerance, an argument, so that one kernel serves every
    rtol (a static tolerance compiled a kernel per rtol: ~15 s each). Vmapped kernels
    choose chord steps or a linearisation for the whole batch (DampedNewton's
    `axis_name`); mapped lanes choose their own.

    Long by design: its body is the one compiled solve (Newton, error estimate,
    extrapolated observables), whose parts share the factored Jacobian; one closure
    keeps them in one trace.
    """
    prob = ShootingProblem(Layout(kind), M, n)

    def single(z0, sv, mesh, op0, reuse0, extrap, newton_tol):
        args = (sv, mesh)
        res = lambda z, a: prob.residual(z, *a)

        def lin(z, a):
            F, bs, _ = prob.linearise_blocks(z, *a)
            return F, factor(bs)

        # op0 and the returned "jac" are the factors' leaves (no custom pytree crosses
        # the kernel's boundary: it can be exported, see _exported)
        op_def = jax.tree.structure(jax.eval_shape(factor, prob.block_shapes()))
        sol = newton_solve(
            res,
            lin,
            z0,
            args,
            rtol=newton_tol,
            atol=newton_tol,
            max_steps=max_steps,
            chord=True,
            axis_name="lanes" if lanes == "vmap" else None,
            op0=jax.tree.unflatten(op_def, op0),
            reuse0=reuse0,
        )
        z = sol.value
        op = last_factor(sol)
        # after chord steps the last factors may be a few per cent off the Jacobian at
        # z (a warm start's): the estimate's chord iterations remove that error
        obs = observe(
            prob,
            z,
            sv,
            mesh,
            with_error=estimate,
            op=op,
            refine=1 if not full else CHORD_MAX,
            extrap=extrap if estimate and full else None,
            chord_tol=newton_tol,
        )
        if estimate and full:
            z = obs.pop("z")
        elif estimate:
            obs.pop("z")
        else:
            obs.update(error_estimate=jnp.array(jnp.nan), seg_error=jnp.full((M,), jnp.nan))
        nres = RESULTS.promote(sol.result)
        nres = RESULTS.where(
            (nres == RESULTS.nonlinear_divergence) & (sol.stats["lam"] == 0),
            RESULTS.line_search_failed,
            nres,
        )
        result = RESULTS.where(
            nres == RESULTS.successful,
            RESULTS.where(obs.pop("valid"), RESULTS.successful, RESULTS.invalid_shape),
            nres,
        )
        lay = prob.layout
        zero = jnp.zeros_like(z[0])
        named = dict(
            L=z[lay.p("L")],
            fc=z[lay.p("fc")],
            P=z[lay.p("P")] if kind.fixed_volume else zero,
            L1=z[lay.p("L1")] if kind.split else zero,
            W0=z[lay.p("W0")] if kind.nematic else zero,
            WL=z[lay.p("WL")] if kind.nematic else zero,
            pole_distance=z[len(lay.params) + 5],
        )
        return dict(
            z=z,
            result=result._value,
            steps=sol.stats["num_steps"],
            jac=jax.tree.leaves(op),
            **named,
            **obs,
        )

    fn = single
    if lanes == "vmap":
        fn = jax.vmap(single, in_axes=(0, 0, None, None, None, None, None), axis_name="lanes")
    elif lanes == "map":

        def fn(z0, sv, *shared):
            return jax.lax.map(lambda lane: single(*lane, *shared), (z0, sv))

    if lanes is not None and n_devices > 1:
        # each device its share of the lanes; Newton's whole-batch choice of a chord step
        # (the pmax over "lanes") is then made per device
        fn = shard_lanes(fn, n_devices, (LANES, LANES, P(), P(), P(), P(), P()))
    return kernel_jit(fn)


#: the fewest lanes a device gets when a stacked batch is shared over the package's CPU
#: devices
LANES_PER_DEVICE = 4


def _auto_sharded(kind, M, n, max_steps, estimate, full, batch, z0, sv, rest):
    """The outputs of a stacked batch shared over the CPU devices the package made (one
    a core), through the lane-sharded kernel's stored export, when that kernel keeps
    every LAPACK call inline there (read from the stored module, `Entry.runs_inline`);
    None otherwise."""
    # at least LANES_PER_DEVICE lanes a device: for fewer, the one-device kernel is as
    # fast and one kernel less to compile
    n_dev = package_devices(batch // LANES_PER_DEVICE)
    if n_dev < 2:
        return None
    lanes = lanes_mode()
    kern = _kernel(kind, M, n, max_steps, lanes, estimate, full, n_dev)
    z0, sv = put_lanes([z0, sv], n_dev, padded_lanes(batch, n_dev))
    args = (z0, sv, *rest)
    tag = _tag(kind, M, n, max_steps, lanes, estimate, full) + f"|devices{n_dev}"
    run = guarded_call(tag, (z0, sv, rest[0]), kern, args)
    return None if run is None else jax.tree.map(lambda a: a[:batch], run())


def _tag(kind, M, n, max_steps, lanes, estimate, full) -> str:
    """The stored export's tag of a solve kernel (one for every Newton tolerance: it
    is an argument)."""
    return f"steady|{kind}|{M}|{n}|{max_steps}|{lanes}|{estimate}|{full}"


@functools.lru_cache(maxsize=64)
def _zero_factors(kind: Kind, M: int, n: int):
    """Zeros in the structure of the factored Jacobian (the kernels' `op0` when there is
    no Jacobian to reuse)."""
    prob = ShootingProblem(Layout(kind), M, n)
    st = jax.eval_shape(factor, prob.block_shapes())
    return [np.zeros(a.shape, a.dtype) for a in jax.tree.leaves(st)]


def observe(
    prob: ShootingProblem,
    z,
    sv,
    mesh,
    with_error: bool = True,
    op=None,
    refine: int = 0,
    extrap=None,
    chord_tol: float = 0.0,
) -> dict:
    """Everything a converged z gives (inside jit, vmappable): the error estimate, area,
    volume, the dense meridian, pole states, neck radius, self-intersection, max |C_k^k|
    and whether the shape is valid (x > 0 inside, 0 <= s0 <= pi, all finite). `op`:
    Newton's last factored Jacobian, reused for the error estimates (else one is
    assembled at z).

    `extrap` (None: off; else a boolean, traced or not): everything for the
    Richardson-extrapolated solution instead of the RK4 solution z (the unknowns `z`,
    dense states, area, volume and its own error estimate; `extrapolated_root`, with at
    most `refine` chord iterations, until a correction is below `chord_tol`). Without
    `extrap` the estimate is the RK4 solution's by step halving (`refine` chord
    iterations on the extrapolated system, `ShootingProblem.error_estimate`)."""
    if with_error and op is None:
        op = factor(prob.linearise_blocks(z, sv, mesh)[1])
    if with_error and extrap is not None:
        # op is Newton's last chord Jacobian, a few per cent off the one at z: its chord
        # iterations contract by ~0.06 each (measured, sigmoid bending), so they run to
        # Newton's tolerance
        X = extrapolated_root(
            prob,
            z,
            sv,
            lambda u, s: (u, s),
            op.solve,
            mesh,
            enabled=jnp.asarray(extrap),
            tol=chord_tol,
            max_iter=refine,
        )
        z = X["u"]
        s, ys, area, volume = X["s"], X["y"], X["area"], X["volume"]
        out = dict(error_estimate=X["error_estimate"], seg_error=X["seg_error"], z=z)
    elif with_error:
        s, ys, area, volume, E = prob.dense_pass(z, sv, mesh)
        dz, local = jax.lax.stop_gradient(
            prob.error_estimate(z, sv, mesh, op=op, E=E, refine=refine)
        )
        err = rel_max(dz, jax.lax.stop_gradient(z))
        seg = jnp.max(jnp.abs(local), axis=-1)
        out = dict(error_estimate=err, seg_error=seg, z=z)
    else:
        s, ys, area, volume, _ = prob.dense_pass(z, sv, mesh)
        out = {}
    return dict(out, **shape_observables(prob, z, sv, s, ys), area=area, volume=volume)


def shape_observables(prob: ShootingProblem, z, sv, s, ys) -> dict:
    """The pole states, neck radius, self-intersection, max |C_k^k| and validity of the
    dense meridian (s, ys) of the unknowns z."""
    lay = prob.layout
    y0, yL = prob.pole_values(z, sv)
    _, _, north, _ = prob.unpack(z)
    x = ys[..., lay.i("x")]
    # the reference arclength s0 runs from 0 to pi (L0) through the interior: a converged
    # state whose s0 overshoots pi inside (x0 = sin s0 < 0 there, so s0 turns back) solves
    # the equations but is no shape of the undeformed sphere (found at la = 0.9, zeta =
    # 1000 from the sphere guess); the tolerance only admits rounding at the poles
    s0 = ys[..., lay.i("s0")]
    in_range = jnp.all((s0 > -1e-6) & (s0 < jnp.pi + 1e-6))
    valid = jnp.all(x > 0) & jnp.all(jnp.isfinite(ys)) & in_range
    # meridian without the duplicated segment junctions
    flat_s = jnp.concatenate([s[0], s[1:, 1:].reshape(-1)])
    flat_y = jnp.concatenate([ys[0], ys[1:, 1:].reshape(-1, lay.n)])
    neck = neck_radius_of(flat_s, flat_y[:, lay.i("x")], flat_y[:, lay.i("psi")])
    inter = self_intersects_of(flat_y[:, lay.i("x")], flat_y[:, lay.i("z")], north[3])
    max_c = jnp.max(jnp.abs(flat_y[:, lay.i("C")]))
    return dict(
        s=s,
        y=ys,
        y0=y0,
        yL=yL,
        neck_radius=neck,
        self_intersects=inter,
        max_abs_C=max_c,
        valid=valid,
    )


def run_kernel(
    kind, mcfg, newton_tol, max_steps, batch, estimate, z0, sv, mesh, guess, extrapolate=True
):
    """One call of the solve kernel, through its stored export when concrete.

    Newton's first factors are the guess's own last Jacobian when it is a single
    solution on the same mesh (its chord steps then need no linearisation), else zeros
    (unused)."""
    M, n = mcfg.total(kind.nematic, kind.split), mcfg.steps
    # True and "full" are the same: the extrapolation with its own estimate
    full = bool(extrapolate)
    lanes = None if batch is None else lanes_mode()
    kern = _kernel(kind, M, n, max_steps, lanes, estimate, full)
    traced = any(isinstance(a, jax.core.Tracer) for a in (z0, sv))
    extrap = np.asarray(bool(extrapolate))
    tol = np.asarray(newton_tol, dtype=np.float64)
    if batch is not None and not traced:
        factors0 = _zero_factors(kind, M, n)
        rest = (mesh, factors0, np.asarray(False), extrap, tol)
        out = _auto_sharded(kind, M, n, max_steps, estimate, full, batch, z0, sv, rest)
        if out is not None:
            return out
        place, padded = lane_sharding(batch)
        if place is not None:
            # several devices (e.g. XLA_FLAGS=--xla_force_host_platform_device_count=2 on
            # a 2-core CPU): the lanes are sharded over them, padded with copies of lane 0
            # to a multiple of their number; jit, not the stored export (which is for one
            # device). Mapped lanes are shard-mapped, each device looping over its own
            # (jit would not partition a loop over the lanes); vmapped lanes (GPUs) are
            # partitioned by jit
            if lanes == "map":
                n_dev = len(jax.devices())
                kern = _kernel(kind, M, n, max_steps, lanes, estimate, full, n_dev)
                z0, sv = put_lanes([z0, sv], n_dev, padded)
            else:
                z0, sv = place(z0), place(sv)
            out = kern(z0, sv, mesh, factors0, np.asarray(False), extrap, tol)
            return jax.tree.map(lambda a: a[:batch], out)
    entry = None
    if not traced:
        tag = _tag(kind, M, n, max_steps, lanes, estimate, full)
        entry = _exported.load(
            tag,
            (z0, sv, mesh),
            lambda: (
                kern,
                (
                    z0,
                    sv,
                    mesh,
                    _zero_factors(kind, M, n),
                    np.asarray(False),
                    np.asarray(True),
                    tol,
                ),
            ),
        )
    if batch is None and guess is not None and not guess.batched and guess.mesh == mcfg:
        # numpy (uncommitted) like the zeros: see guess_vector
        op0, reuse0 = [np.asarray(a) for a in guess.jac], np.asarray(True)
    else:
        op0 = entry.zeros(3) if entry is not None else _zero_factors(kind, M, n)
        reuse0 = np.asarray(False)
    return (entry.call if entry is not None else kern)(z0, sv, mesh, op0, reuse0, extrap, tol)


def result_item(value):
    """A RESULTS item from the kernels' integer code."""
    return jax.tree.unflatten(_RESULT_DEF, [value])


_RESULT_DEF = jax.tree.structure(RESULTS.successful)


def per_mesh(mesh, name: str, make):
    """`make()`, kept on a cached (read-only) mesh under `name` (computed once per mesh)."""
    got = mesh.__dict__.get(name)
    if got is None:
        got = make()
        if not mesh.grids.flags.writeable:  # a cached mesh (see _mesh._built)
            object.__setattr__(mesh, name, got)
    return got


def mesh_arrays(mesh) -> dict:
    """The traced part of a built mesh, as the kernels take it (on the device once per
    cached mesh)."""
    return per_mesh(
        mesh, "_device", lambda: {"grids": jnp.asarray(mesh.grids), "half": jnp.asarray(mesh.half)}
    )


def dense_t_grid(mesh):
    """The normalised coordinate of the dense points, every segment in increasing s."""

    def make():
        t = np.array(mesh.grids)
        t[-1] = t[-1, ::-1]
        return jnp.asarray(t)

    return per_mesh(mesh, "dense_t_grid", make)
