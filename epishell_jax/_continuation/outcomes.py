"""What a lane of the continuation driver does with its kernel call's answer (a mixin of
`Driver`): its first point (`_init_done`, with the damped `solve_steady` as fallback),
the first point of a switched branch (`_switch_done`), and an attempted step
(`_step_done`: accept, look for events, remesh, adapt the step; or reject)."""

from __future__ import annotations

import logging
import math

import numpy as np

from .._steady.defaults import default_density
from .._steady.solve import solve_steady
from .events import bp_value
from .lane import INVALID, OK

log = logging.getLogger("epishell_jax.continuation")


class LaneOutcomes:
    """Methods of `Driver` that update a lane from its kernel output `ob` (they use its
    state: opts, lanes' meshes, W, segments, and the meshing and event methods)."""

    def _init_done(self, b, lane, ob) -> None:
        if int(ob["result"]) == OK:
            if self._refine_mesh(lane, ob):
                return
            lane.u, lane.tau = ob["u"].copy(), ob["tau"].copy()
            lane.dense = ob["y"].copy()
            lane.phase = "step"
            if self._refine_mesh(lane, ob, segments=True):
                # the finest steps miss rtol: the point is carried onto twice the
                # segments (`_regrid`) and its re-converged state is the first row
                lane.row_pending = True
                return
            lane.rows.append(self._row(lane, ob, 0.0))
            return
        if lane.fallback:
            lane.stop = "newton_failed"
            return
        # the undamped corrector did not converge from the sphere: damped solve_steady
        lane.fallback = True
        sol = solve_steady(
            self.scenes[b],
            rtol=self.opts.rtol,
            segments=self.segments,
            steps=lane.steps,
            eps=self.opts.eps,
            throw=False,
            max_steps_per_segment=self.opts.max_steps_per_segment,
        )
        if not bool(sol.success) or sol.mesh.segments != self.segments:
            lane.stop = "newton_failed"
            return
        lane.u = np.concatenate([np.asarray(sol.z), [lane.u[-1]]])
        lane.steps = sol.mesh.steps
        # the solution's own nodes: below 16 steps the pole segments are shorter (their
        # geometric grid reaches less far), so the nodes depend on the steps
        lane.nodes = (
            self._mcfg(sol.mesh.steps)
            .build(
                self.kind.split,
                default_density(self.kind, self.sv[b]),
                fine_poles=self.kind.nematic,
            )
            .nodes
        )

    def _switch_done(self, lane, ob) -> None:
        """The first point of a switched branch: its first row, or the end."""
        if int(ob["result"]) != OK:
            lane.stop = "newton_failed"
            return
        if self._refine_mesh(lane, ob, move=False):
            return
        lane.u, lane.tau = ob["u"].copy(), ob["tau"].copy()
        lane.dense = ob["y"].copy()
        lane.rows.append(self._row(lane, ob, 0.0))
        lane.phase = "step"

    def _step_done(self, lane, ob, ds) -> None:
        """The host-side outcome of one lane's attempt: accept (and look for events,
        remesh, grow the step) or reject (halve the step, or stop the lane).

        Long by design: a decision table whose branches read the same few numbers."""
        o = self.opts
        ok = int(ob["result"]) == OK and float(ob["cos"]) > o.cos_min
        if not ok:
            why = (
                "tangent_turn"
                if int(ob["result"]) == OK
                else ("invalid_shape" if int(ob["result"]) == INVALID else "corrector")
            )
            rej = lane.rejected
            rej[why] = rej.get(why, 0) + 1
            log.debug(
                "rejected ds=%.3g (%s): iterations %d, last correction %.2e, cos %.4f",
                ds,
                why,
                int(ob["iters"]),
                float(ob["last_correction"]),
                float(ob["cos"]),
            )
            lane.ds = 0.5 * ds
            if why == "corrector" and ds < 0.05 * o.ds_max:
                # the corrector's signature of too long segments: it keeps failing at
                # steps already small (the tube study's collapse, the step hovering at a
                # few 1e-2; failures while a large step is halved are ordinary)
                lane.small_failures += 1
                if o.adapt_segments and lane.small_failures >= 6:
                    self.grow_to = max(self.grow_to, 2 * self.segments)
            if lane.ds < o.ds_min:
                if self._can_grow() and self.grow_to == self.segments:
                    self.grow_to = 2 * self.segments
                elif not self._can_grow():
                    lane.stop = "newton_failed"
            return
        if self._refine_mesh(lane, ob, segments=True):
            return
        u0, t0 = lane.u, lane.tau
        sig = float(np.sum(self.W * t0 * (ob["u"] - u0)))
        prev = lane.rows[-1]
        # terminal events first: the branch ends where they happen
        if bool(ob["self_intersects"]) and not prev["self_intersects"]:
            self._start_search(
                lane, "self_contact", u0, t0, (0.0, 1.0, prev), (sig, -1.0, self._row(lane, ob, ds))
            )
            return
        neck = float(ob["neck_radius"])
        if math.isfinite(neck) and neck < o.neck_stop:
            f0 = prev["neck_radius"] - o.neck_stop if math.isfinite(prev["neck_radius"]) else 1.0
            self._start_search(
                lane,
                "neck",
                u0,
                t0,
                (0.0, f0, prev),
                (sig, neck - o.neck_stop, self._row(lane, ob, ds)),
            )
            return
        p_new = float(ob["u"][-1])
        if not lane.final and (float(u0[-1]) - o.to) * (p_new - o.to) < 0:
            # the corrector crossed the end value (the predictor stopped short of it):
            # take the last step onto it from the last accepted point instead; else the
            # branch would run on past `to` (the step test looks ahead from each point)
            lane.land = True
            return
        # accept
        lane.u, lane.tau = ob["u"].copy(), ob["tau"].copy()
        lane.dense = ob["y"].copy()
        lane.moves = 0
        self._check_segments(lane, ob)
        lane.rows.append(self._row(lane, ob, ds))
        tp_old, tp_new = float(t0[-1]), float(ob["tau"][-1])
        if lane.natural and abs(tp_new) < o.natural_threshold:
            lane.natural = False
        it = int(ob["iters"])
        # a corrector of <= 4 iterations (to newton_tol, from the tangent predictor)
        # is easy: grow; 5-6: keep; more: shrink
        lane.ds = (
            min(o.ds_max, ds * o.grow) if it <= 4 else (ds if it <= 6 else max(o.ds_min, 0.7 * ds))
        )
        if lane.final:
            lane.stop = "reached"
        elif len(lane.rows) - 1 >= o.max_steps:
            lane.stop = "max_steps"
        if tp_old * tp_new < 0:
            self._start_search(
                lane,
                "fold",
                u0,
                t0,
                (0.0, tp_old, prev),
                (sig, tp_new, lane.rows[-1]),
                resume_stop=lane.stop,
            )
            lane.stop = None
        elif self._branch_point_between(prev, lane.rows[-1]):
            new = lane.rows[-1]
            # the search re-anchors at its bracket ends: their RK4 points and tangents
            prev["_u"], prev["_tau"] = u0.copy(), t0.copy()
            new["_u"], new["_tau"] = lane.u.copy(), lane.tau.copy()
            self._start_search(
                lane,
                "branch_point",
                u0,
                t0,
                (0.0, prev["bp_sign"], prev),
                (sig, bp_value(new, prev["bp_logdet"]), new),
                resume_stop=lane.stop,
            )
            lane.search.update(ref=prev["bp_logdet"], tau_ref=t0.copy())
            lane.stop = None

    def _branch_point_between(self, prev, new) -> bool:
        """The test function changed sign between two accepted rows on the same
        segments (its sign is defined up to a constant of the system's size)."""
        return (
            prev["mesh_segments"] == new["mesh_segments"]
            and prev.get("bp_sign", 0.0) * new["bp_sign"] < 0
            and math.isfinite(prev["bp_logdet"])
            and math.isfinite(new["bp_logdet"])
        )
