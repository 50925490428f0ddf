"""The continuation loop over a batch of lanes (one lane = one branch).

Each iteration builds one request per lane (an attempted step, a point of an event
search, or an idle repeat for a finished lane), makes one call of the vmapped attempt
kernel for all lanes (shard-mapped over the package's CPU devices, one a core, where its
LAPACK calls are small enough to run there at once), and then updates every lane in
numpy (`outcomes`): accept or reject the step, adapt its length, detect and locate
events, stop. A
lane whose point misses `rtol` first moves its nodes (equidistributing the error, when
it is unevenly spread) and then doubles its RK4 steps per segment; the live lanes share
the finest such mesh (one kernel call per iteration), and the unknowns carry over
unchanged.
"""

from __future__ import annotations

import sys
import time

import numpy as np
from tqdm.auto import tqdm

from .. import _ledger
from .._discretisation.mesh import MultipleShooting
from .._discretisation.shooting import ShootingProblem
from .._model.equations import Layout
from .._solver.newton import newton_tolerance
from .._steady.defaults import default_density
from .._steady.guesses import sphere_guess
from .calls import KernelCalls
from .checkpoint import Checkpointing
from .corrector import param_index, secant_point, weights
from .events import EventSearch, probe_across
from .lane import Lane
from .meshing import LaneMeshing
from .options import Options, initial_steps
from .outcomes import LaneOutcomes
from .rows import RowAssembly


class Driver(KernelCalls, LaneMeshing, EventSearch, LaneOutcomes, RowAssembly, Checkpointing):
    """State and loop of a batch of branches (the state is plain numpy, so it pickles)."""

    def __init__(self, scenes, opts: Options, steps: int | None = None, place=None, pad_to=None):
        """`place`: optional, puts a stacked lane array on the devices (sharding);
        `pad_to`: lanes per kernel call (a multiple of the device count; default B)."""
        self.scenes = list(scenes)
        self.opts = opts
        kind = self.scenes[0].kind
        self.kind = kind
        self.layout = Layout(kind)
        self.B = len(self.scenes)
        self.segments = opts.segments  # shooting segments, shared by all lanes
        self.grow_to = self.segments  # segments some lane asked for (applied between steps)
        self.sv = np.stack([np.asarray(s.values()) for s in self.scenes])
        if steps is None:
            steps = initial_steps(kind, opts, self.sv)
        self.steps = steps  # initial RK4 steps per segment (each lane refines its own)
        self.place = place
        self.pad_to = self.B if pad_to is None else pad_to
        self._mesh_cache = {}  # lane -> (key, its mesh arrays)
        self.pidx = param_index(opts.param)
        self.iterations = 0
        prob = self._prob(steps)
        self.N = prob.size
        self.W = weights(prob)
        self.lanes = []
        for b in range(self.B):
            p0 = float(self.sv[b, self.pidx])
            density = default_density(self.kind, self.sv[b])
            mesh0 = self._mcfg(steps).build(self.kind.split, density, fine_poles=self.kind.nematic)
            z0 = sphere_guess(prob, self.sv[b], mesh0)
            tau = np.zeros(self.N + 1)
            tau[-1] = 1.0 if opts.to > p0 else -1.0
            self.lanes.append(
                Lane(
                    u=np.concatenate([z0, [p0]]),
                    tau=tau,
                    ds=opts.ds,
                    steps=steps,
                    nodes=mesh0.nodes,
                )
            )

    # ---- mesh -----------------------------------------------------------------------
    def _prob(self, steps):
        return ShootingProblem(self.layout, self.M, steps)

    def _resize(self) -> None:
        prob = self._prob(8)
        self.N = prob.size
        self.W = weights(prob)
        self._mesh_cache = {}

    @property
    def chunks(self) -> int:
        """Shooting segments in each pole region (> 1: the nematic kinds)."""
        return self._mcfg(8).pole_chunks(self.kind.nematic, self.kind.split)

    @property
    def M(self) -> int:
        """Shooting segments, the nematic kinds' pole chunks included."""
        return self._mcfg(8).total(self.kind.nematic, self.kind.split)

    def _mcfg(self, steps):
        return MultipleShooting(segments=self.segments, steps=steps, eps=self.opts.eps)

    def _mesh(self, b, steps):
        """Lane b's mesh: its own (possibly moved) nodes, `steps` RK4 steps each."""
        return self._mcfg(steps).build(
            self.kind.split, nodes=self.lanes[b].nodes, fine_poles=self.kind.nematic
        )

    def _mesh_np(self, b, steps) -> dict:
        """Lane b's mesh as the kernel takes it (numpy), kept until its nodes or steps
        change (building it on every call was ~10 % of a warm diagram)."""
        nodes = self.lanes[b].nodes
        key = (steps, np.asarray(nodes).tobytes())
        hit = self._mesh_cache.get(b)
        if hit is None or hit[0] != key:
            m = self._mesh(b, steps)
            hit = (key, {"grids": np.asarray(m.grids), "half": np.asarray(m.half)})
            self._mesh_cache[b] = hit
        return hit[1]

    @property
    def _newton_tol(self) -> float:
        return newton_tolerance(self.opts.rtol)

    @property
    def done(self) -> bool:
        return all(lane.stop is not None for lane in self.lanes)

    # ---- requests ---------------------------------------------------------------------
    def _request(self, lane):
        N, W, o = self.N, self.W, self.opts
        u, tau = lane.u, lane.tau
        ep = np.zeros(N + 1)
        ep[-1] = 1.0
        if lane.stop is not None or lane.awaiting_segments:
            # a finished lane is never stacked into a call: no arrays (its u and tau may
            # have another size than W, when the live lanes doubled their segments after
            # it stopped); nor is one waiting for more segments (`_regrid` resumes it)
            return None, None, None, None, 0.0, ("idle",)
        if lane.phase == "init":
            return u, u, tau, ep, 0.0, ("init",)
        if lane.phase == "remesh":
            return u, u, tau, W * tau, 0.0, ("remesh",)
        if lane.phase == "switch":
            # off a branch point along the bifurcating direction tau: on the plane
            # through u normal to it (`switch_branch` put u there)
            return u, u, tau, W * tau, 0.0, ("switch",)
        if lane.search is not None:
            sr = lane.search
            sig = secant_point(sr["lo"][:2], sr["hi"][:2])
            if sr["kind"] == "self_contact":
                sig = 0.5 * (sr["lo"][0] + sr["hi"][0])
            elif sr["kind"] == "branch_point":
                # a secant point and a probe just across its zero by turns (no
                # Illinois: the bracket's values stay exact), or the point
                # `_bp_search_done` asked for after a failure
                if sr.get("next") is not None:
                    sig = sr["next"]
                elif sr["n"] % 2:
                    sig = probe_across(sr["lo"][:2], sr["hi"][:2])
            u0, t0 = sr["u0"], sr["tau0"]
            return u0 + sig * t0, u0, t0, W * t0, sig, ("search", sig)
        ds = lane.ds
        p, tp = u[-1], tau[-1]
        lane.final = False
        land, lane.land = getattr(lane, "land", False), False
        if tp != 0 and (land or (p + ds * tp - o.to) * (p - o.to) < 0):
            lane.final = True
            dp = o.to - p
            return u + tau * (dp / tp), u, tau, ep, dp, ("step", ds)
        if lane.natural:
            return u + ds * tau, u, tau, ep, ds * tp, ("step", ds)
        return u + ds * tau, u, tau, W * tau, ds, ("step", ds)

    # ---- one iteration ------------------------------------------------------------------
    def iterate(self) -> None:
        """One kernel call per mesh in use: the lanes on that mesh, padded with idle
        copies to the full batch, or to `_width` once most lanes have finished (fixed
        shapes: one compiled kernel per mesh and width)."""
        t_start = time.perf_counter()
        c_start = _ledger.snapshot().get("compile", 0.0)
        in_calls = c_calls = 0.0
        self._maybe_regrid()
        reqs = [self._request(lane) for lane in self.lanes]
        live = [b for b in range(self.B) if reqs[b][5][0] != "idle"]
        # one mesh for all live lanes, the finest any of them needs: every kernel call
        # costs a full (padded) batch, so two meshes would cost two calls; the unknowns
        # carry over unchanged (same nodes)
        if live:
            top = max(self.lanes[b].steps for b in live)
            for b in live:
                self.lanes[b].steps = top
        # groups fixed before any lane is updated (an update may change a lane's mesh);
        # an event search's finer steps are a call of their own
        groups = {}
        for b in live:
            groups.setdefault(self.lanes[b].point_steps, []).append(b)
        for steps, group in sorted(groups.items()):
            width, narrow = self._width(len(group), steps, group[0])
            rows = group + [group[k % len(group)] for k in range(width - len(group))]

            # padding lanes repeat a live lane's request; their outputs are dropped
            def stack(k, rows=rows):
                return np.stack([np.asarray(reqs[b][k], dtype=float) for b in rows])

            g = np.array([reqs[b][4] for b in rows], dtype=float)
            meshes = [self._mesh_np(b, steps) for b in rows]
            mesh = {k: np.stack([m[k] for m in meshes]) for k in meshes[0]}
            args = [stack(0), stack(1), stack(2), stack(3), g, self.sv[rows]]
            compiled = _ledger.snapshot().get("compile", 0.0)
            t_call = time.perf_counter()
            out = {k: np.asarray(v) for k, v in self._call(steps, args, mesh).items()}
            dt = time.perf_counter() - t_call
            self._charge_padding(steps, width, narrow, dt)
            in_calls += dt
            c_call = _ledger.snapshot().get("compile", 0.0) - compiled
            c_calls += c_call
            # the call's time without its compile, shared out by the lanes' phases
            run = max(dt - c_call, 0.0)
            for b in group:
                _ledger.charge(_ledger.PHASE_KIND[reqs[b][5][0]], run / len(group))
            for j, b in enumerate(group):
                lane = self.lanes[b]
                ob = {k: v[j] for k, v in out.items()}
                meta = reqs[b][5]
                if meta[0] == "init":
                    self._init_done(b, lane, ob)
                elif meta[0] == "switch":
                    self._switch_done(lane, ob)
                elif meta[0] == "remesh":
                    self._remesh_done(lane, ob)
                elif meta[0] == "search":
                    self._search_done(lane, ob, meta[1])
                else:
                    self._step_done(lane, ob, meta[1])
        self.iterations += 1
        # the host's share, without what it compiled (a fallback solve_steady)
        c_host = _ledger.snapshot().get("compile", 0.0) - c_start - c_calls
        _ledger.charge("driver", max(time.perf_counter() - t_start - in_calls - c_host, 0.0))

    # ---- loop ---------------------------------------------------------------------------
    def run(self, progress=None, checkpoint=None, callback=None, every: float = 10.0):
        last = time.monotonic()
        while not self.done:
            self.iterate()
            if progress is not None:
                progress(self)
            if checkpoint is not None and (time.monotonic() - last > every or self.done):
                self.save(checkpoint)
                last = time.monotonic()
            if callback is not None:
                callback(self)


def tqdm_progress(total: int, desc: str):
    """A progress callback drawing a tqdm bar of accepted steps on stderr."""

    bar = tqdm(total=total, desc=desc, file=sys.stderr, leave=False, dynamic_ncols=True)

    def update(driver: Driver):
        n = sum(len(lane.rows) for lane in driver.lanes)
        bar.n = min(n, total)
        ctrl = [lane.rows[-1]["control"] for lane in driver.lanes if lane.rows]
        done = sum(lane.stop is not None for lane in driver.lanes)
        bar.set_postfix(lanes_done=f"{done}/{driver.B}", control=f"{ctrl[-1]:.4g}" if ctrl else "-")
        if driver.done:
            bar.close()

    return update
