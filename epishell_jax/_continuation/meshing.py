"""Mesh adaptation of the continuation lanes (a mixin of `Driver`): a lane whose point
misses rtol first moves its shooting nodes (equidistributing the error, when it is
unevenly spread) and then doubles its RK4 steps per segment; the unknowns carry over
by interpolation and the point is re-converged (phase "remesh"). Segments double for
all lanes together between steps when a shape needs them (`segment_rule`)."""

from __future__ import annotations

import logging

import numpy as np

from .._discretisation.mesh import MultipleShooting
from .._discretisation.remesh import density_function, monitor_density, transfer, uneven
from .._discretisation.segment_rule import MAX_SEGMENTS, curvature_integral_dense, segments_needed
from .._steady.guesses import t_to_s
from .lane import OK

log = logging.getLogger("epishell_jax.continuation")


class LaneMeshing:
    """Methods of `Driver` that adapt the lanes' meshes (they use its state)."""

    def _refine_mesh(self, lane, ob, move: bool = True, segments: bool = False) -> bool:
        """If the point misses rtol: move the nodes (equidistributing the error) when the
        error is unevenly spread, else double the lane's RK4 steps; the caller retries.
        With the steps at `max_steps_per_segment` and `segments`, ask for twice the
        segments (applied between steps, from the lane's last accepted point) while they
        may grow; past that the point is accepted and its row marked
        `tolerance_not_met`."""
        if float(ob["error_estimate"]) <= self.opts.rtol:
            return False
        if (
            move
            and lane.dense is not None
            and lane.moves < 2
            and uneven(ob["seg_error"], lane.nodes, pole=self.chunks)
        ):
            self._move_nodes(lane, ob["seg_error"])
            return True
        if lane.steps < self.opts.max_steps_per_segment:
            lane.steps = min(2 * lane.steps, self.opts.max_steps_per_segment)
            lane.moves = 0
            return True
        if segments and self._can_grow():
            self.grow_to = max(self.grow_to, 2 * self.segments)
            lane.awaiting_segments = True
            return True
        return False

    def _move_nodes(self, lane, seg_error) -> None:
        """Re-place the nodes for the error of the attempted point; the current point is
        carried over by interpolation and re-converged (phase "remesh")."""
        edges, rho = monitor_density(lane.nodes, seg_error, pole=self.chunks)
        new = (
            self._mcfg(lane.steps)
            .build(self.kind.split, density_function(edges, rho), fine_poles=self.kind.nematic)
            .nodes
        )
        u, tau = self._carried(lane, new, self.segments)
        lane.saved = dict(u=lane.u, tau=lane.tau, nodes=lane.nodes, dense=lane.dense)
        lane.update(u=u, tau=tau, nodes=new, phase="remesh")
        lane.moves += 1

    def _carried(self, lane, new, old_segments: int):
        """The lane's point (u, tau) carried from its nodes, on `old_segments` segments,
        onto the nodes `new` (on the current segments): the node states by cubic
        interpolation of its dense states in t, the tangent's node part linearly (only
        its direction matters); the global and pole unknowns unchanged."""
        # the stored dense states may come from before the last doubling of the steps
        n_old = lane.dense.shape[1] - 1
        old_mesh = MultipleShooting(segments=old_segments, steps=n_old, eps=self.opts.eps).build(
            self.kind.split, nodes=lane.nodes, fine_poles=self.kind.nematic
        )
        t_old = old_mesh.grids.copy()
        t_old[-1] = t_old[-1, ::-1]
        Y = transfer(t_old, lane.dense, self.kind.split, new[1:-2])
        prob = self._prob(8)
        head = prob.p + prob.n_pole
        u = np.concatenate([lane.u[:head], Y.reshape(-1), lane.u[-1:]])
        tY = lane.tau[head:-1].reshape(len(lane.nodes) - 3, -1)
        tY = np.stack([np.interp(new[1:-2], lane.nodes[1:-2], c) for c in tY.T], axis=1)
        tau = np.concatenate([lane.tau[:head], tY.reshape(-1), lane.tau[-1:]])
        return u, tau

    def _remesh_done(self, lane, ob) -> None:
        saved = lane.saved
        lane.saved = None
        cos = self._global_cos(ob["tau"], lane.tau)
        if int(ob["result"]) == OK and abs(cos) > self.opts.cos_min:
            tau = ob["tau"] if cos > 0 else -ob["tau"]
            lane.update(u=ob["u"].copy(), tau=tau.copy(), dense=ob["y"].copy(), phase="step")
            if lane.row_pending:
                lane.rows.append(self._row(lane, ob, 0.0))
                lane.row_pending = False
            return
        if saved is None:  # a new segment count (`_regrid`): nothing to go back to
            lane.stop = "newton_failed"
            return
        # the moved mesh did not work out: back to the old nodes, more steps instead
        lane.update(
            u=saved["u"], tau=saved["tau"], nodes=saved["nodes"], dense=saved["dense"], phase="step"
        )
        lane.steps = min(2 * lane.steps, self.opts.max_steps_per_segment)

    def _global_cos(self, t_new, t_old) -> float:
        """cos of the angle between two tangents on their mesh-independent parts (the
        global and pole unknowns and the control): the node part of a carried tangent is
        interpolated (linearly: near a closing neck it is far off, cos 0.38 on the whole
        vector for a point that converged in two iterations)."""
        prob = self._prob(8)
        g = np.r_[np.arange(prob.p + prob.n_pole), len(t_new) - 1]
        w, a, b = self.W[g], t_new[g], t_old[g]
        den = np.sqrt(np.sum(w * a * a) * np.sum(w * b * b))
        return float(np.sum(w * a * b) / den) if den > 0 else 0.0

    def _dense_coordinates(self, lane, u):
        """(t, s) (M, n+1) of the lane's dense states, every segment in increasing t, for
        the point u (its L and L1)."""
        lay = self.layout
        b = next(i for i, la in enumerate(self.lanes) if la is lane)
        t = self._mesh_np(b, lane.point_steps)["grids"].copy()
        t[-1] = t[-1, ::-1]
        L1 = float(u[lay.p("L1")]) if self.kind.split else 0.0
        return t, t_to_s(t, self.kind.split, float(u[lay.p("L")]), L1)

    def _can_grow(self) -> bool:
        return self.opts.adapt_segments and 2 * self.segments <= MAX_SEGMENTS

    def _check_segments(self, lane, ob) -> None:
        """Ask for more segments when the accepted shape needs them (l / R rule)."""
        if not self.opts.adapt_segments:
            return
        t, s = self._dense_coordinates(lane, ob["ux"])
        need = segments_needed(
            curvature_integral_dense(self.layout, t, s, np.asarray(ob["y"])), self.segments
        )
        self.grow_to = max(self.grow_to, need)

    def _maybe_regrid(self) -> None:
        """Move every live lane to `grow_to` segments once all of them stand at an
        accepted point (no event search, remesh or start in progress)."""
        if self.grow_to <= self.segments:
            return
        live = [lane for lane in self.lanes if lane.stop is None]
        if any(lane.phase != "step" or lane.search is not None for lane in live):
            return
        self._regrid(self.grow_to)

    def _regrid(self, segments: int) -> None:
        """Carry every live lane's last accepted point (its dense states, by cubic
        interpolation in t) onto `segments` segments placed with the density of its
        current nodes; each lane re-converges it (phase "remesh") and continues from
        there."""
        old_segments = self.segments
        log.info("continuation: %d -> %d shooting segments", old_segments, segments)
        self.segments = segments
        self._resize()
        for lane in self.lanes:
            if lane.stop is not None:
                continue
            # the lane's own node density, twice the nodes: nodes moved into a neck or a
            # tube stay there (the default placement put a closing neck of radius 1.4e-3
            # between two nodes, and its point did not re-converge: la 0.8, free volume)
            edges = lane.nodes[self.chunks : len(lane.nodes) - self.chunks]
            density = density_function(edges, 1.0 / np.diff(edges))
            new = (
                self._mcfg(lane.steps)
                .build(self.kind.split, density, fine_poles=self.kind.nematic)
                .nodes
            )
            u, tau = self._carried(lane, new, old_segments)
            lane.update(
                u=u,
                tau=tau,
                nodes=new,
                phase="remesh",
                saved=None,
                awaiting_segments=False,
                moves=0,
                small_failures=0,
                ds=max(lane.ds, self.opts.ds),
            )
