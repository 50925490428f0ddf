"""`evolve`: dynamics of an active shell from the sphere (App. "Numerical method for the
dynamics of active shells"), one scene or a stacked batch (on a CPU each lane's own loop,
the lanes spread over the CPU devices; on a GPU one vmapped loop)."""

from __future__ import annotations

import functools
import math

import jax
import jax.numpy as jnp
import numpy as np
from jax.sharding import PartitionSpec as P
from scipy.interpolate import CubicSpline
from tqdm import tqdm

from .._collocation.nematic import NematicField, sphere_guess
from .._collocation.surface import SF, SURFACE_FIELDS, Surface, sphere_surface
from .._collocation.velocity import VEL_FIELDS, VF
from .._discretisation.sampling import half_interpolants
from .._distributed.chunks import check_chunk_size
from .._distributed.client import check_client
from .._distributed.dynamics import evolve_chunked
from .._model.equations import IDX, L0, strain
from .._model.observables import neck_radius_of
from .._model.scene import Kind, Scene
from .._options import UNSET, merge, positive
from .._solver.compile import kernel_jit
from .._solver.sharding import (
    LANES,
    inline_everywhere,
    lane_sharding,
    lanes_mode,
    padded_lanes,
    put_lanes,
    shard_lanes,
)
from .nodes import equidistributed, mesh_weights
from .options import EvolveOptions
from .stepping import (
    STOP,
    STOP_CODES,
    StepOptions,
    StepState,
    advance,
    strongly_typed,
)
from .trajectory import Trajectory
from .update import volume_area


def initial_nodes(kind: Kind, sv: np.ndarray, n_nodes: int) -> np.ndarray:
    """Reference arclengths s0 of the nodes on the sphere: the equidistribution of the
    redistribution monitor (`nodes.mesh_weights`) on the undeformed sphere, i.e.
    uniform for a step profile, and for a sigmoid ~8x denser at the transition (so that
    the source terms in d_s zeta are resolved) with graded spacing around it. The nodes
    then move with the material (and are redistributed when `evolve(remesh=...)` sees
    them drift from the monitor)."""
    s = np.linspace(0.0, L0, n_nodes)
    if kind.profile != "sigmoid":
        return s
    return np.asarray(_sphere_equidistribution(kind, n_nodes)(jnp.asarray(sv)))


@functools.lru_cache(maxsize=16)
def _sphere_equidistribution(kind: Kind, n_nodes: int):

    def f(sv):
        def it(s, _):
            sf, W = mesh_weights(kind, sv, sphere_surface(s))
            return equidistributed(sf, W, n_nodes), None

        s, _ = jax.lax.scan(it, jnp.linspace(0.0, L0, n_nodes), None, length=12)
        return s

    return kernel_jit(f)


@functools.lru_cache(maxsize=16)
def _kernels(kind: Kind, opts: StepOptions, lanes: str | None, n_devices: int):
    """The jitted (advance, observe) of a run. `lanes`: None for one scene; for a stacked
    batch "vmap" (all lanes in one vmapped loop, each iteration a solve in every running
    lane: what a GPU wants) or "map" (each lane's own loop, the lanes one after the
    other, `n_devices` devices side by side each on its share of the lanes: what a CPU
    wants, where a batched small factorisation costs what the lanes' single ones cost,
    and a vmapped loop would also compute the branches a lane does not take)."""

    def one(state, t_target, sv, tol_t):
        # the conserved volume (state.V0) is the discrete volume of the initial sphere
        return advance(state, t_target, kind, sv, opts, tol_t=tol_t, batched=lanes == "vmap")

    def observe_one(st):
        # the state carries its velocity (and q): `advance` solved them on it
        surf, v = st.surf, st.vel
        extra = {} if st.nem_field is None else dict(q=st.nem_field.q, w=st.nem_field.w)
        vol, area = volume_area(surf)
        x = surf.y[:, SF["x"]]
        neck = neck_radius_of(surf.s, x, surf.y[:, SF["psi"]])
        return dict(
            velocity=v.y,
            P=v.P,
            fc=v.fc,
            dVdt=v.dVdt,
            zc=v.zc,
            volume=vol,
            area=area,
            pole_distance=surf.y[-1, SF["z"]] - surf.y[0, SF["z"]],
            equator_radius=jnp.max(x),
            neck_radius=neck,
            max_vn=jnp.max(jnp.abs(v.y[:, VF["vn"]])),
            **extra,
        )

    adv, observe = one, observe_one
    if lanes == "vmap":
        observe = jax.vmap(observe_one)
    elif lanes == "map":

        def adv(state, t_target, sv, tol_t):
            return jax.lax.map(lambda a: one(a[0], t_target, a[1], tol_t), (state, sv))

        def observe(st):
            return jax.lax.map(observe_one, st)

        if n_devices > 1:
            adv = shard_lanes(adv, n_devices, (LANES, P(), LANES, P()))
            observe = shard_lanes(observe, n_devices, LANES)
    # the step's matrix products are tiny (6 x 6 blocks): on a CPU, single-threaded
    # Eigen products make a step ~20 % cheaper than waking the other threads for them
    return kernel_jit(adv, single_threaded=True), kernel_jit(observe)


def _lane_devices(kind: Kind, opts: StepOptions, state, sv) -> int:
    """How many CPU devices a stacked batch's "map" kernel runs on: all JAX sees (the
    package makes one a core; up to one a lane) when the kernel and its observables keep
    every LAPACK call inline there (else two devices could deadlock), else one."""
    n = min(len(jax.devices()), int(sv.shape[0]))
    if n < 2:
        return 1
    padded = padded_lanes(int(sv.shape[0]), n)
    state, sv = jax.tree.map(lambda a: np.zeros((padded, *np.shape(a)[1:]), a.dtype), (state, sv))
    adv, observe = _kernels(kind, opts, "map", n)
    t = np.zeros(())
    return n if inline_everywhere(adv, (state, t, sv, t), observe, (state,)) else 1


def kernel_options(o: EvolveOptions) -> StepOptions:
    """The static options of the stepping kernels for the run options `o`. tol_t enters
    the kernels traced (0 here): one compilation serves every tolerance."""
    return StepOptions(
        scheme=o.scheme,
        tol_t=0.0,
        mu_t=float(o.mu_t),
        sigma_t=float(o.sigma_t),
        relax_tol=float(o.relax_tol),
        neck_threshold=float(o.neck_threshold),
        stops=o.stop,
        dt_max=float(o.dt_max),
        max_steps=int(o.max_steps),
        project_volume=bool(o.project_volume),
        curvature=o.curvature,
        extrapolate=bool(o.extrapolate),
        remesh=0.0 if o.remesh is None else math.log(float(o.remesh)),
    )


def check_dynamics_values(kind: Kind, sv: np.ndarray, name: str = "scene") -> None:
    """The material values the dynamics needs (eager, before anything compiles); `name`
    is the argument the message names."""
    if np.any(sv[..., IDX["eta_cb"]] <= 0):
        raise ValueError(f"{name}.eta_cb must be > 0 for the dynamics")
    if np.any(sv[..., IDX["eta_b"]] <= 0):
        raise ValueError(f"{name}.eta_b must be > 0 for the dynamics (explicit stepping)")
    if kind.nematic and np.any(np.asarray(sv[..., IDX["lc"]]) >= 0.5):
        raise ValueError(f"{name}.lc must be < 1/2 for a nematic run (no ordered state)")


def evolve(
    scene: Scene,
    *,
    t_end: float,
    options: EvolveOptions | None = None,
    scheme: str = UNSET,
    tol_t: float = UNSET,
    save_every: float | None = UNSET,
    stop: tuple[str, ...] = UNSET,
    nodes: int = UNSET,
    dt0: float = UNSET,
    dt_max: float = UNSET,
    relax_tol: float = UNSET,
    neck_threshold: float = UNSET,
    mu_t: float = UNSET,
    sigma_t: float = UNSET,
    max_steps: int = UNSET,
    project_volume: bool = UNSET,
    curvature: str = UNSET,
    extrapolate: bool = UNSET,
    remesh: float | None = UNSET,
    progress: bool = False,
    client=None,
    chunk_size: int | None = None,
) -> Trajectory:
    """Evolve `scene` from the undeformed sphere until `t_end` or a stop event.

    **Arguments:**

    - `scene`: a `Scene` with a smooth profile ("sigmoid" or "gaussian"), or "step" with
      la = 1 (homogeneous). Nematic scenes (zeta_n, zeta_cn) re-solve q on every shape
      (`solve_nematic`'s collocation on the material nodes, warm-started from the last
      q; from the sphere profile at t = 0); or a stacked batch (`stack_scenes`), run as one
      computation with a stop per lane (on a CPU each lane's own step loop, the lanes
      shared out over the CPU devices when its kernel is safe there, see
      `_solver/lapack_guard.py`; on a GPU one vmapped loop).
    - `t_end`: final time (units tau_a).
    - `options`: an `EvolveOptions` (its fields are the keywords below, which override
      them; defaults: those of `EvolveOptions()`).
    - `scheme`: "rkc" (default; Runge-Kutta-Chebyshev steps, stable far beyond the
      Euler limit) or "doubling" (the paper's Euler pair with step doubling).
    - `tol_t`: tolerance on the step error eps_t (see `EvolveOptions`).
    - `save_every`: interval between saved states (default t_end / 50).
    - `stop`: which events end a lane: "relaxed" (max |v_n| < relax_tol after the
      activity ramp), "neck" (neck radius < neck_threshold), "self_contact" (poles
      touching or the meridian crossing itself).
    - `nodes`: number of material nodes (collocation intervals + 1).
    - `mu_t`, `sigma_t`: the time ramp of the activities (eq:profile_smooth_zetac).
    - `project_volume`: for fixed volume, restore V = V0 after each step (the Euler
      secant step changes V at O(dt^2)).
    - `curvature`: "geometric" (default: C_k^k, d_s C_k^k, C_phi^phi re-derived from
      psi after each step, see `update.curvature_from_shape`) or "carried" (the
      paper's separate updates of C_k^k and d_s C_k^k).
    - `extrapolate`: ("doubling") Richardson-extrapolate the two half steps (second order).
    - `remesh`: a factor > 1 (default 1.5), or None for material nodes throughout.
      After an accepted step, when some interval holds more than `remesh` times (or
      less than 1 / `remesh` of) its share of int rho ds, the nodes are redistributed
      to equidistribute it (`nodes.mesh_weights`: curvature plus the sigmoid
      transition) and the fields carried over by their splines. Needed where material
      nodes drain out of a constricting neck or a thin tube.
    - `progress`: show a tqdm progress bar over the saved states (with `client`: over
      the finished lanes).
    - `client`: a `dask.distributed.Client` (stacked batches only): the lanes are cut
      into chunks of `chunk_size` lanes (default: four chunks per worker thread, at most
      16), each run as one vmapped batch on a worker; the trajectories are joined in
      order (a chunk that stopped earlier repeats its last state, `saved` False). The
      lanes of a batch are independent, so this is the whole batch's trajectory.
      `chunk_size` without a client runs the chunks one after the other here.

    **Returns:** a `Trajectory`.

    Long by design: every argument is validated before anything is compiled, then the
    single-lane or batched kernels run in one loop over the save intervals; each part is
    a few lines in order.
    """
    if not isinstance(scene, Scene):
        raise ValueError(f"scene must be an epishell_jax.Scene, got {type(scene).__name__}")
    positive("t_end", t_end)
    check_client(client)
    check_chunk_size(chunk_size)
    chunked = client is not None or chunk_size is not None
    if chunked and not scene.batched:
        raise ValueError("client, chunk_size: only for a stacked batch of scenes (stack_scenes)")
    o = merge(
        EvolveOptions,
        options,
        scheme=scheme,
        tol_t=tol_t,
        save_every=save_every,
        stop=stop,
        nodes=nodes,
        dt0=dt0,
        dt_max=dt_max,
        relax_tol=relax_tol,
        neck_threshold=neck_threshold,
        mu_t=mu_t,
        sigma_t=sigma_t,
        max_steps=max_steps,
        project_volume=project_volume,
        curvature=curvature,
        extrapolate=extrapolate,
        remesh=remesh,
    )
    save_every = t_end / 50 if o.save_every is None else o.save_every
    nodes, dt0 = o.nodes, o.dt0
    kind = scene.kind
    if kind.split:
        raise ValueError(
            "scene.profile: the dynamics needs a smooth profile ('sigmoid' or "
            "'gaussian'), or 'step' with la = 1"
        )
    sv = np.asarray(scene.values())
    check_dynamics_values(kind, sv)
    batch = scene.batch_size
    if chunked:
        return evolve_chunked(
            scene,
            t_end,
            o.replace(save_every=save_every),
            client=client,
            chunk_size=chunk_size,
            progress=progress,
        )
    kopts = kernel_options(o)
    lanes = None if batch is None else lanes_mode()

    def init(svb):
        s0 = initial_nodes(kind, svb, nodes)
        surf = sphere_surface(jnp.asarray(s0))
        nem = nem_field = None
        if kind.nematic:
            nem = jnp.asarray(np.stack(sphere_guess(s0, float(svb[IDX["lc"]])), axis=-1))
            nem_field = NematicField.zeros(len(s0))
        return StepState.start(surf, dt0, nem=nem, nem_field=nem_field)

    svj = jnp.asarray(sv)
    n_devices = 1
    if batch is None:
        state = strongly_typed(init(sv))
    else:
        states = [init(sv[b]) for b in range(batch)]
        state = strongly_typed(jax.tree.map(lambda *a: jnp.stack(a), *states))
        if lanes == "vmap":
            place, _ = lane_sharding(batch)
        else:
            n_devices = _lane_devices(kind, kopts, state, sv)
            place = None
            if n_devices > 1:
                padded = padded_lanes(batch, n_devices)
                place = lambda a: put_lanes(a, n_devices, padded)
        if place is not None:
            # several devices: the lanes are sharded over them (padded to a multiple of
            # their number; the padding is cut off below)
            state, svj = jax.tree.map(place, state), place(sv)
    adv, observe = _kernels(kind, kopts, lanes, n_devices)
    n_save = int(math.ceil(t_end / save_every - 1e-9))
    targets = [min(t_end, (k + 1) * save_every) for k in range(n_save)]
    tol = jnp.asarray(float(o.tol_t))
    state = adv(state, jnp.asarray(0.0), svj, tol)  # only the solves on the sphere
    records = [(state, observe(state))]
    bar = None
    if progress:
        bar = tqdm(total=len(targets), desc="evolve", unit="save")
    for tt in targets:
        state = adv(state, jnp.asarray(tt), svj, tol)
        records.append((state, observe(state)))
        if bar is not None:
            bar.update(1)
            bar.set_postfix(
                t=float(np.max(np.asarray(state.t))), steps=int(np.max(np.asarray(state.steps)))
            )
        if np.all(np.asarray(state.stop) != STOP["running"]):
            break
    if bar is not None:
        bar.close()
    if batch is not None:  # drop the padding lanes
        cut = lambda tree: jax.tree.map(lambda a: np.asarray(a)[:batch], tree)
        records = [(cut(st), cut(ob)) for st, ob in records]
        state = cut(state)
    stop_code = np.asarray(state.stop)
    stop_code = np.where(stop_code == STOP["running"], STOP["t_end"], stop_code)
    reason = (
        [STOP_CODES[int(c)] for c in stop_code] if batch is not None else STOP_CODES[int(stop_code)]
    )
    ax = 1 if batch is not None else 0
    stackr = lambda f: np.stack([np.asarray(f(r)) for r in records], axis=ax)
    t = stackr(lambda r: r[0].t)
    # a state is "saved" for a lane if the lane was still running before it
    saved = np.ones_like(t, bool)
    if t.shape[-1] > 1:
        saved[..., 1:] = np.diff(t, axis=-1) > 0
    return Trajectory(
        scene=scene,
        t=t,
        saved=saved,
        s=stackr(lambda r: r[0].surf.s),
        fields={
            **{k: stackr(lambda r, i=i: r[0].surf.y[..., i]) for i, k in enumerate(SURFACE_FIELDS)},
            **{k: stackr(lambda r, k=k: r[1][k]) for k in ("q", "w") if kind.nematic},
        },
        velocity={
            k: stackr(lambda r, i=i: r[1]["velocity"][..., i]) for i, k in enumerate(VEL_FIELDS)
        },
        observables={
            k: stackr(lambda r, k=k: r[1][k])
            for k in records[0][1]
            if k not in ("velocity", "q", "w")
        },
        stop_reason=reason,
        t_stop=np.asarray(state.t),
        steps=np.asarray(state.steps),
        rejected=np.asarray(state.rejected),
        remeshes=np.asarray(state.remeshes),
        solves=np.asarray(state.solves),
        options=o.replace(save_every=save_every),
    )


#: the area strain, one compiled call (op by op: a few ms of dispatch)
_strain = jax.jit(strain, static_argnums=0)


def surface_from_steady(state, nodes: int = 129) -> Surface:
    """The `Surface` of a steady state on `nodes` nodes uniform in s (the Hermite
    interpolant of its dense output; C_phi^phi = sin psi / x, C_s^s at the poles; d_s
    C_k^k from the interpolant of C). A smooth scene only (no split interval, where C jumps)."""

    if state.batched or state.kind.split:
        raise ValueError("state: a single steady state of a smooth scene (no split at L1)")
    if isinstance(nodes, bool) or not isinstance(nodes, int) or nodes < 9:
        raise ValueError(f"nodes must be an integer >= 9, got {nodes!r}")
    lay = state.layout
    ((sp, region, _),) = half_interpolants(state)
    s = np.linspace(0.0, float(state.L), nodes)
    Y = sp(s)
    d = {k: Y[:, lay.i(k)] for k in ("x", "z", "psi", "C", "s0")}
    d["x"][[0, -1]] = 0.0
    d["z"] = d["z"] - d["z"][0]
    d["dC"] = sp(s, 1)[:, lay.i("C")]
    d["dC"][[0, -1]] = 0.0
    pole = np.zeros(nodes, bool)
    pole[[0, -1]] = True
    d["Cp"] = np.where(pole, 0.5 * d["C"], np.sin(d["psi"]) / np.where(pole, 1.0, d["x"]))
    d["u"] = np.asarray(_strain(lay, jnp.asarray(Y), region, jnp.asarray(state.scene.values())))
    return Surface(
        s=jnp.asarray(s), y=jnp.asarray(np.stack([d[k] for k in SURFACE_FIELDS], axis=-1))
    )


def delta_shape(state: dict, steady) -> float:
    """Delta_shape of App. "Numerical convergence to steady state": the mean distance
    between a dynamic state (`state`: a dict with s, x, z at the nodes, e.g.
    `Trajectory.final`) and a `SteadyState`, on 1000 points uniform in s / L, both
    south poles at z = 0."""

    pr = steady.sample(4000)
    sg = np.linspace(0.0, 1.0, 1000)
    L = state["s"][-1]
    xd = CubicSpline(state["s"] / L, state["x"])(sg)
    zd = CubicSpline(state["s"] / L, state["z"] - state["z"][0])(sg)
    xs = CubicSpline(pr["s"] / pr["s"][-1], pr["x"])(sg)
    zs = CubicSpline(pr["s"] / pr["s"][-1], pr["z"])(sg)
    return float(np.mean(np.hypot(xd - xs, zd - zs)))
