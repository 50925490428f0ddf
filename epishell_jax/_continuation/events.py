"""Event location of the continuation lanes (a mixin of `Driver`): a sign change of a
test function (fold: d param / ds; branch point: det of the augmented Jacobian; neck:
neck radius - neck_stop; self-contact) between two accepted points starts a bisection
along the secant, one kernel call per iteration, until the event is located; terminal
events end the branch."""

from __future__ import annotations

import math

import numpy as np

from .branch import Event
from .corrector import secant_point
from .lane import OK


def bp_value(row, ref: float) -> float:
    """The branch-point test function of a row, det of the augmented Jacobian scaled by
    exp(-ref) (its magnitude spans many decades along a branch; the secant needs only
    its values near the zero)."""
    return row["bp_sign"] * math.exp(max(-700.0, min(700.0, row["bp_logdet"] - ref)))


#: a branch-point search ends once its bracket is this narrow in the control: the zero
#: of the straight line through its ends is then within (width^2 / 8) |f'' / f'| ~ 1e-8
#: of the test function's (the issue asks for 1e-6)
BP_BRACKET = 2e-4
#: the nearest a probe comes to the secant zero: the corrector fails within ~2e-5 of a
#: branch point (both branches cross every plane through it)
BP_PROBE = 5e-5


def probe_across(lo, hi) -> float:
    """The next point of a branch-point search after a secant point: just across the
    secant zero of the bracket (sigma, f) ends, on the side of the end farther from it,
    twice the nearer end's distance away (at least `BP_PROBE`, at most halfway to the
    far end). The secant point before it lands next to the zero on one side (the test
    function is smooth there); this one brackets the zero from the other side, so two
    points shrink the bracket from a step's length to a few 1e-4."""
    (s0, _), (s1, _) = lo, hi
    est = secant_point(lo, hi)
    near, far = (s0, s1) if abs(est - s0) <= abs(est - s1) else (s1, s0)
    step = min(max(2.0 * abs(est - near), BP_PROBE), 0.5 * abs(far - est))
    return est + math.copysign(step, far - near)


def _zero_of(p_lo, f_lo, p_hi, f_hi, points) -> float:
    """The zero of the branch-point test function: inverse quadratic interpolation
    through the three evaluated points nearest to the bracket's secant zero (the test
    function's curvature moves the secant's zero by up to ~1e-6 on a 2e-4 bracket), or
    that secant zero when fewer points or a repeated value leave no parabola."""
    lin = p_lo + (p_hi - p_lo) * f_lo / (f_lo - f_hi)
    near = sorted(points, key=lambda pf: abs(pf[0] - lin))[:3]
    fs = [f for _, f in near]
    if len(near) < 3 or len(set(fs)) < 3:
        return lin
    value = 0.0
    for i, (p, f) in enumerate(near):
        others = [g for j, g in enumerate(fs) if j != i]
        value += p * np.prod([g / (g - f) for g in others])
    lo, hi = min(p_lo, p_hi), max(p_lo, p_hi)
    return float(value) if lo <= value <= hi else lin


class EventSearch:
    """Methods of `Driver` that locate events (they use its state)."""

    def _start_search(self, lane, kind, u0, t0, lo, hi, resume_stop=None):
        """Locate an event between lo and hi = (sigma, f, row): points at arclength sigma
        from u0 along the plane normal to t0, where f changes sign."""
        # the row just before the event (the far point of a fold or a branch point is
        # already appended)
        row = len(lane.rows) - (2 if kind in ("fold", "branch_point") else 1)
        lane.search = dict(
            kind=kind,
            u0=u0.copy(),
            tau0=t0.copy(),
            lo=lo,
            hi=hi,
            side=None,
            n=0,
            row=row,
            resume_stop=resume_stop,
        )

    def _bp_search_done(self, lane, ob, sig) -> None:
        """One point of a branch-point search. The corrector is singular at the point
        itself (both branches cross every plane through it), so next to it it fails or
        lands on the crossing branch (its tangent then turns away from the old one):
        such a point has no test-function value, and the next one goes halfway towards
        the far end of the bracket. The zero is interpolated on the bracket left after
        `max_search` points or once it is below `BP_BRACKET` in the control."""
        sr = lane.search
        sr["n"] += 1
        o = self.opts
        # every evaluated point (control, f), the bracket's first ends included
        sr.setdefault("points", [(sr[e][2]["control"], sr[e][1]) for e in ("lo", "hi")])
        # on the branch being followed: its tangent near the one where the search began
        # (the crossing branch's, at a pitchfork, is orthogonal to it)
        along = float(np.sum(self.W * ob["tau"] * sr["tau_ref"]))
        if int(ob["result"]) == OK and along > 0.9:
            row = self._row(lane, ob, sig)
            row["_u"], row["_tau"] = ob["u"].copy(), ob["tau"].copy()
            f = bp_value(row, sr["ref"])
            side = "lo" if f * sr["lo"][1] > 0 else "hi"
            sr[side] = (sig, f, row)
            sr["points"].append((row["control"], f))
            sr["next"] = None
            # the next points start from this one (a predictor error ~ their distance
            # squared, small enough for Newton beside the singular point)
            self._anchor(sr, row, self.W)
        else:
            lo_s, hi_s = sr["lo"][0], sr["hi"][0]
            far = lo_s if abs(sig - lo_s) > abs(sig - hi_s) else hi_s
            sr["next"] = 0.5 * (sig + far)
        (_, f_lo, r_lo), (_, f_hi, r_hi) = sr["lo"], sr["hi"]
        p_lo, p_hi = r_lo["control"], r_hi["control"]
        # the bracket stops shrinking once both ends stand at the edge of the region
        # where the corrector fails (measured: +-2e-5 in the control): 4 points without
        # progress end the search
        widths = sr.setdefault("widths", [])
        widths.append(abs(p_hi - p_lo))
        stalled = len(widths) > 4 and widths[-1] >= 0.9 * widths[-5]
        if abs(p_hi - p_lo) >= BP_BRACKET and sr["n"] < o.max_search and not stalled:
            return
        value = _zero_of(p_lo, f_lo, p_hi, f_hi, sr["points"])
        # the located point becomes a row (before the far point): the bracket end
        # nearer the zero
        best = r_lo if abs(p_lo - value) <= abs(p_hi - value) else r_hi
        if not any(r is best for r in lane.rows):
            lane.rows.insert(len(lane.rows) - 1, best)
        row = next(i for i, r in enumerate(lane.rows) if r is best)
        lane.events.append(Event("branch_point", float(value), row, False))
        lane.search = None
        lane.stop = sr["resume_stop"]

    def _finer_search_steps(self, lane, ob) -> bool:
        """A search point that misses rtol is computed again on twice the RK4 steps (up
        to `max_steps_per_segment`): the located row is one of the search's points, and
        near a branch point, where the corrector's Jacobian is close to singular, it
        can miss rtol where the rows on either side met it (measured: 1.7e-5 against
        rtol 1e-6 on 16 x 32 steps). The steps are the search's own (`Lane.point_steps`:
        the other lanes, and this one after the search, keep theirs), and keep the
        unknowns' layout, so the bracket and its plane stay valid. A point on the
        finest steps keeps its mark `tolerance_not_met`."""
        steps = lane.point_steps
        if float(ob["error_estimate"]) <= self.opts.rtol:
            return False
        if steps >= self.opts.max_steps_per_segment:
            return False
        lane.search["steps"] = min(2 * steps, self.opts.max_steps_per_segment)
        return True

    @staticmethod
    def _anchor(sr, row, W) -> None:
        """Re-parametrise a branch-point search from `row` (a bracket end holding its
        RK4 point `_u` and tangent `_tau`): the planes normal to its tangent, the
        bracket ends' arclengths measured from it."""
        u0, t0 = row["_u"], row["_tau"]
        sr["u0"], sr["tau0"] = u0.copy(), t0.copy()
        for end in ("lo", "hi"):
            _, f, r = sr[end]
            sr[end] = (float(np.sum(W * t0 * (r["_u"] - u0))), f, r)

    def _search_done(self, lane, ob, sig) -> None:
        sr = lane.search
        if int(ob["result"]) == OK and self._finer_search_steps(lane, ob):
            return  # the same point again, on twice the RK4 steps
        if sr["kind"] == "branch_point":
            self._bp_search_done(lane, ob, sig)
            return
        sr["n"] += 1
        o = self.opts
        ok = int(ob["result"]) == OK
        if ok:
            row = self._row(lane, ob, sig)
            if sr["kind"] == "fold":
                f = float(ob["tau"][-1])
            elif sr["kind"] == "neck":
                nk = float(ob["neck_radius"])
                f = nk - o.neck_stop if math.isfinite(nk) else 1.0
            else:
                f = -1.0 if bool(ob["self_intersects"]) else 1.0
            pt = (sig, f, row)
            # Illinois: when the same end is replaced twice running, halve the other's f
            side = "lo" if f * sr["lo"][1] > 0 else "hi"
            other = "hi" if side == "lo" else "lo"
            if sr["side"] == side:
                o_s, o_f, o_r = sr[other]
                sr[other] = (o_s, 0.5 * o_f, o_r)
            sr[side] = pt
            sr["side"] = side
        else:
            # no solution there: a plain bisection step towards lo
            sr["hi"] = (sig, sr["hi"][1], sr["hi"][2])
            sr["side"] = None
        p_lo, p_hi = sr["lo"][2]["control"], sr["hi"][2]["control"]
        f_lo, f_hi = sr["lo"][1], sr["hi"][1]
        kind = sr["kind"]
        tol_f = {"fold": 1e-10, "neck": 1e-4 * o.neck_stop, "self_contact": -1.0}[kind]
        tol_p = 1e-6 if kind == "self_contact" else 1e-8
        small = ok and abs(f) < tol_f
        if not (small or abs(p_hi - p_lo) < tol_p or sr["n"] >= o.max_search):
            return
        if small:
            value = pt[2]["control"]
        elif kind == "self_contact" or f_lo == f_hi:
            value = 0.5 * (p_lo + p_hi)
        else:
            value = p_lo + (p_hi - p_lo) * f_lo / (f_lo - f_hi)
        terminal = kind != "fold"
        lane.events.append(Event(kind, float(value), int(sr["row"]), terminal))
        lane.search = None
        folds = sum(e.kind == "fold" for e in lane.events)
        if terminal:
            lane.rows.append(sr["lo"][2])
            lane.stop = kind
        elif kind == "fold" and o.max_folds is not None and folds >= o.max_folds:
            lane.stop = "max_folds"  # after the fold's far point (the branch's last row)
        else:
            lane.stop = sr["resume_stop"]
