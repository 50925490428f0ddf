"""Event location of the continuation lanes (a mixin of `Driver`): a sign change of a
test function (fold: d param / ds; neck: neck radius - neck_stop; self-contact) between
two accepted points starts a bisection along the secant, one kernel call per iteration,
until the event is located; terminal events end the branch."""

from __future__ import annotations

import math

from .branch import Event
from .lane import OK


class EventSearch:
    """Methods of `Driver` that locate events (they use its state)."""

    def _start_search(self, lane, kind, u0, t0, lo, hi, resume_stop=None):
        """Locate an event between lo and hi = (sigma, f, row): points at arclength sigma
        from u0 along the plane normal to t0, where f changes sign."""
        # the row just before the event (a fold's far point is already appended)
        row = len(lane.rows) - (2 if kind == "fold" else 1)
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

    def _search_done(self, lane, ob, sig) -> None:
        sr = lane.search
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
