"""Independent scipy reference solver for steady shapes of active epithelial shells.

A plain `scipy.integrate.solve_bvp` implementation of the stationary shape equations of
Khoromskaia & Salbreux (App. "Numerical methods to determine steady state shapes",
eq:ode_tss - eq:ode_I, eq:volume, pole limits eq:limit_SP / eq:limit_NP, boundary
conditions eq:steadystate_bc1/2), used to cross-check the JAX solver. Units R0 = kappa = 1,
L0 = pi, reference volume V0 = 4 pi / 3.

State, in this order (bracketed entries only when present)::

    y = (tss, tns, C, psi, x, z, s0, [q, w], I, [v])

q, w exist for nematic scenes (any nematic activity nonzero), v for fixed volume. The
unknown parameters are ``p = (L, fc, [P], [W0, WL], [L1])``: P for fixed volume, W0 and WL
(the pole values of w') for nematic scenes, L1 for a step profile with la < 1. In that last
case [0, L1] (active) and [L1, L] (passive) are mapped each onto tau in [0, 1] and their
states are stacked; every function is continuous at L1 except C, which jumps by
(dzeta_c - dzeta_cn q) / 2 so that the bending moment stays continuous.

At the poles (tau = 0 of the first / tau = 1 of the last segment) the analytic limits are
used; they are the regular terms of the right-hand side with C_phi^phi = C_s^s = C / 2,
every cos(psi)/x term vanishing, I/x^2 -> +fc/2 (south) and -fc/2 (north), w' -> W0, WL.
tss' = -C tns / 2 and C' = (tns - d_s zeta_c) / 2 are kept in their general form (the paper
writes 0 for both, which holds once tns(L) = 0 is reached).
"""

from __future__ import annotations

import functools
import math

import numpy as np
from scipy.integrate import cumulative_trapezoid, solve_bvp
from scipy.special import expit

V0 = 4.0 * math.pi / 3.0
_NEMATIC = ("zeta_n", "zeta_cn", "zeta_n0", "zeta_cn0")


def _sigmoid(s0, mu, sigma):
    """f(s0, mu, sigma) = 1 - 1/(1 + exp(-(s0 - mu)/sigma)) (eq:sigmoidal) and df/ds0."""
    f = expit(-(s0 - mu) / sigma)
    return f, -f * (1.0 - f) / sigma


def _gaussians(s0, width):
    """The authors' smooth profile: +1 Gaussian at the north pole, -1 at the south pole,
    both of standard deviation `width` in units of L0 = pi, taken here as functions of
    the reference arclength s0 (the authors' ode_smooth.m evaluates them on the deformed,
    normalised arclength instead). Returns chi and d chi / d s0."""
    r = s0 / math.pi
    gn = np.exp(-((r - 1.0) ** 2) / (2.0 * width**2))
    gs = np.exp(-(r**2) / (2.0 * width**2))
    return gn - gs, (-gn * (r - 1.0) + gs * r) / (width**2 * math.pi)


@functools.lru_cache(maxsize=8)
def _sphere_nematic(lc):
    """Nematic order on the fixed unit sphere (eq:ode_nematic_1/2), q(0) = q(pi) = 0.

    Returns (solution object on s in [0, pi], W0, WL); the branch with q ~ 1 in the bulk.
    """

    def fun(s, y, p):
        q, w = y
        pole = (s == 0.0) | (s == math.pi)
        cot = np.where(pole, 0.0, np.cos(s) / np.where(pole, 1.0, np.sin(s)))
        bulk = q * (q * q - 1.0) / (2.0 * lc * lc) + cot * (4.0 * cot * q - w)
        return np.vstack([w, np.where(s == 0.0, p[0], np.where(s == math.pi, p[1], bulk))])

    def bc(ya, yb, p):
        return np.array([ya[0], ya[1], yb[0], yb[1]])

    s = np.linspace(0.0, math.pi, 201)
    ell = 2.0 * lc
    ga, gb = np.exp(-((s / ell) ** 2)), np.exp(-(((math.pi - s) / ell) ** 2))
    q = (1.0 - ga) * (1.0 - gb)
    w = 2 * s / ell**2 * ga * (1.0 - gb) - 2 * (math.pi - s) / ell**2 * gb * (1.0 - ga)
    p0 = [2.0 / ell**2, 2.0 / ell**2]
    sol = solve_bvp(fun, bc, s, np.vstack([q, w]), p=p0, tol=1e-8, max_nodes=100000)
    if not sol.success:
        raise RuntimeError(f"nematic sphere solve failed: {sol.message}")
    return sol, float(sol.p[0]), float(sol.p[1])


class _Problem:
    """Layout, right-hand side and boundary conditions of one scene."""

    def __init__(self, scene):
        self.sc = scene
        self.nematic = any(scene[k] != 0.0 for k in _NEMATIC)
        self.fixed = scene["volume"] == "fixed"
        if scene["profile"] not in ("step", "sigmoid", "gaussian"):
            raise ValueError(
                f"profile must be 'step', 'sigmoid' or 'gaussian', got {scene['profile']!r}"
            )
        if scene["volume"] not in ("free", "fixed"):
            raise ValueError(f"volume must be 'free' or 'fixed', got {scene['volume']!r}")
        if not 0.0 < scene["la"] <= 1.0:
            raise ValueError(f"la must be in (0, 1], got {scene['la']!r}")
        self.split = scene["profile"] == "step" and scene["la"] < 1.0
        self.names = ("tss", "tns", "C", "psi", "x", "z", "s0")
        self.names += ("q", "w") if self.nematic else ()
        self.names += ("I",) + (("v",) if self.fixed else ())
        self.ix = {k: i for i, k in enumerate(self.names)}
        self.n = len(self.names)
        self.pnames = ("L", "fc") + (("P",) if self.fixed else ())
        self.pnames += ("W0", "WL") if self.nematic else ()
        self.pnames += ("L1",) if self.split else ()
        self.ip = {k: i for i, k in enumerate(self.pnames)}

    # -- activity -------------------------------------------------------------------------
    def chi(self, s0, seg):
        """Activity indicator chi and d chi / d s0 on segment seg (0 active, 1 passive)."""
        if self.sc["profile"] == "sigmoid":
            return _sigmoid(s0, self.sc["la"] * math.pi, self.sc["width"] * math.pi)
        if self.sc["profile"] == "gaussian":
            return _gaussians(s0, self.sc["la"])
        on = 1.0 if seg == 0 else 0.0
        return np.full_like(s0, on), np.zeros_like(s0)

    def act(self, name, chi):
        """Value of the activity `name` (e.g. "zeta_c") for indicator chi."""
        bg = self.sc["zeta0" if name == "zeta" else name + "0"]
        return bg + self.sc[name] * chi

    def strain(self, tss, q, chi):
        """Area strain u = (tss - zeta + zeta_n q) / (2K)."""
        return (tss - self.act("zeta", chi) + self.act("zeta_n", chi) * q) / (2.0 * self.sc["K"])

    # -- equations ------------------------------------------------------------------------
    def _ds(self, y, p, seg, south, north):
        """dy/ds on one segment; `south`/`north` mark columns sitting on a pole."""
        ix, ip = self.ix, self.ip
        tss, tns, C, psi, x, _, s0 = y[:7]
        zero = np.zeros_like(x)
        q = y[ix["q"]] if self.nematic else zero
        w = y[ix["w"]] if self.nematic else zero
        I = y[ix["I"]]
        fc = p[ip["fc"]]
        P = p[ip["P"]] if self.fixed else 0.0
        pole = south | north
        xs = np.where(pole, 1.0, x)
        sp, cp = np.sin(psi), np.cos(psi)
        Cpp = np.where(pole, 0.5 * C, sp / xs)
        Css = C - Cpp
        cot = np.where(pole, 0.0, cp / xs)
        chi, dchi = self.chi(s0, seg)
        zn, zcn = self.act("zeta_n", chi), self.act("zeta_cn", chi)
        u = self.strain(tss, q, chi)
        x0 = np.where(pole, 1.0, np.sin(s0))
        ds0 = np.where(pole, 1.0 / np.sqrt(1.0 + u), x / (x0 * (1.0 + u)))
        dchi_ds = dchi * ds0
        I_x2 = np.where(south, 0.5 * fc, np.where(north, -0.5 * fc, I / xs**2))
        d = [
            2.0 * cot * zn * q - Css * tns - fc * sp,
            2.0 * Cpp * zn * q + Css * tss - 0.5 * P - I_x2 + fc * cp,
            0.5
            * (
                tns
                - self.sc["zeta_c"] * dchi_ds
                + self.sc["zeta_cn"] * dchi_ds * q
                + zcn * (w + 2.0 * cot * q)
            ),
            Css,
            cp,
            sp,
            ds0,
        ]
        if self.nematic:
            lc = self.sc["lc"]
            bulk = q * (q * q - 1.0) / (2.0 * lc * lc) + cot * (4.0 * cot * q - w)
            W0, WL = p[ip["W0"]], p[ip["WL"]]
            d += [w, np.where(south, W0, np.where(north, WL, bulk))]
        d.append(x * fc)
        if self.fixed:
            d.append(math.pi * x * x * sp)
        return np.vstack(d)

    def fun(self, tau, y, p):
        """dy/dtau for solve_bvp (one or two stacked unit-interval segments)."""
        L = p[self.ip["L"]]
        south, north = tau == 0.0, tau == 1.0
        if not self.split:
            return L * self._ds(y, p, 0, south, north)
        L1, n, none = p[self.ip["L1"]], self.n, np.zeros_like(south)
        return np.vstack(
            [L1 * self._ds(y[:n], p, 0, south, none), (L - L1) * self._ds(y[n:], p, 1, none, north)]
        )

    def bc(self, ya, yb, p):
        """eq:steadystate_bc1/2, plus matching and s0(L1) = la pi for a split domain."""
        ix, n = self.ix, self.n
        a, b = (ya[:n], yb[n:]) if self.split else (ya, yb)
        opt = ["q", "w"] if self.nematic else []
        r = [a[ix[k]] for k in ["tns", "x", "z", "psi", "s0", "I"] + opt]
        r += [b[ix["x"]], b[ix["psi"]] - math.pi, b[ix["s0"]] - math.pi, b[ix["I"]]]
        r += [b[ix[k]] for k in opt]
        if self.fixed:
            r += [a[ix["v"]], b[ix["v"]] - V0]
        if self.split:
            left, right = yb[:n], ya[n:]
            jump = np.zeros(n)
            q1 = left[ix["q"]] if self.nematic else 0.0
            jump[ix["C"]] = 0.5 * (self.sc["zeta_c"] - self.sc["zeta_cn"] * q1)
            r += list(right - left - jump)
            r.append(left[ix["s0"]] - self.sc["la"] * math.pi)
        return np.array(r)

    # -- initial guesses ------------------------------------------------------------------
    def _nematic_fill(self, s, L):
        """q, w of the fixed-sphere nematic solution stretched onto [0, L]."""
        sol, _, _ = _sphere_nematic(self.sc["lc"])
        qw = sol.sol(np.clip(s * math.pi / L, 0.0, math.pi))
        return qw[0], qw[1] * math.pi / L

    def _sphere(self):
        """Source description of the unit sphere with the nematic field on it."""

        def state(s, left):
            out = dict(
                tss=0 * s,
                tns=0 * s,
                C=2 + 0 * s,
                psi=s,
                x=np.sin(s),
                z=1 - np.cos(s),
                s0=s,
                I=0 * s,
                v=math.pi * (2 / 3 - np.cos(s) + np.cos(s) ** 3 / 3),
            )
            if self.nematic:
                out["q"], out["w"] = self._nematic_fill(s, math.pi)
            return out

        return state, math.pi, None, {}, np.linspace(0, math.pi, 101)

    @staticmethod
    def _from_result(res):
        """Source description of a previous result dict (its solution and parameters).

        A source is (state(s, left) -> dict of profiles, L, L1 or None, parameters, nodes
        in s); `left` picks the active side at s = L1.
        """
        names, sol, L, L1 = res["names"], res["sol"], res["L"], res["L1"]
        n = len(names)

        def state(s, left):
            if L1 is None:
                return dict(zip(names, sol.sol(s / L), strict=True))
            in1 = (s < L1) | ((s <= L1) if left else False)
            y1 = sol.sol(np.clip(s / L1, 0, 1))[:n]
            y2 = sol.sol(np.clip((s - L1) / (L - L1), 0, 1))[n:]
            return dict(zip(names, np.where(in1, y1, y2), strict=True))

        if L1 is None:
            nodes = sol.x * L
        else:
            nodes = np.concatenate([sol.x * L1, L1 + (L - L1) * sol.x])
        params = {k: res[k] for k in ("fc", "P", "W0", "WL") if res.get(k) is not None}
        return state, L, L1, params, np.unique(nodes)

    def initial(self, guess):
        """Mesh, stacked state and parameter vector for solve_bvp."""
        state, L, L1_src, params, nodes = self._from_result(guess) if guess else self._sphere()
        L1 = None
        if self.split:  # where the source reaches s0 = la pi
            L1 = float(np.interp(self.sc["la"] * math.pi, state(nodes, True)["s0"], nodes))
        if self.split and L1_src is not None:  # keep the source's mesh (it serves both halves)
            tau = guess["sol"].x
        elif self.split:
            tau = np.concatenate([nodes[nodes <= L1] / L1, (nodes[nodes >= L1] - L1) / (L - L1)])
        else:
            tau = nodes / L
        tau = np.unique(np.concatenate([np.clip(tau, 0, 1), np.linspace(0, 1, 21)]))
        tau = tau[np.concatenate([[True], np.diff(tau) > 1e-9])]
        tau[-1] = 1.0
        segs = [(L1 * tau, True), (L1 + (L - L1) * tau, False)] if self.split else [(L * tau, True)]
        blocks = []
        for s, left in segs:
            st = state(s, left)
            if self.nematic and "q" not in st:
                st["q"], st["w"] = self._nematic_fill(s, L)
            if self.fixed and "v" not in st:
                fine = np.linspace(0, L, 4001)
                sf = state(fine, True)
                vf = cumulative_trapezoid(
                    math.pi * sf["x"] ** 2 * np.sin(sf["psi"]), fine, initial=0.0
                )
                st["v"] = np.interp(s, fine, vf)
            blocks.append(np.vstack([st[k] for k in self.names]))
        _, W0, WL = _sphere_nematic(self.sc["lc"]) if self.nematic else (None, 0.0, 0.0)
        defaults = dict(
            L=L, fc=0.0, P=0.0, L1=L1, W0=W0 * (math.pi / L) ** 2, WL=WL * (math.pi / L) ** 2
        )
        defaults.update(params)
        p = np.array([defaults[k] for k in self.pnames], dtype=float)
        return tau, np.vstack(blocks), p

    # -- output ---------------------------------------------------------------------------
    def sample(self, res, n_sample):
        """Profiles on n_sample points uniform in s in [0, L]."""
        state, L, L1, _, _ = self._from_result(res)
        s = np.linspace(0.0, L, n_sample)
        st = state(s, True)
        q = st["q"] if self.nematic else np.zeros_like(s)
        seg = (s > L1).astype(int) if self.split else np.zeros(s.size, int)
        chi = np.where(seg == 0, self.chi(st["s0"], 0)[0], self.chi(st["s0"], 1)[0])
        pole = np.zeros(s.size, bool)
        pole[[0, -1]] = True
        Cpp = np.where(pole, 0.5 * st["C"], np.sin(st["psi"]) / np.where(pole, 1.0, st["x"]))
        out = {k: st[k] for k in ("x", "z", "psi", "C", "tss", "tns", "s0")}
        out.update(s=s, q=q, Cpp=Cpp, Css=st["C"] - Cpp, u=self.strain(st["tss"], q, chi))
        return out


def _solve(prob, tau, y, p, tol, max_nodes, rounds=6):
    """solve_bvp, preceded by Newton rounds on the fixed initial mesh.

    solve_bvp allows at most 8 Newton iterations per mesh and refines wherever the
    residual is still large, so a warm start that is not close enough (a continuation
    step) makes it refine almost every interval. Running it first with max_nodes equal to
    the mesh size lets Newton finish on the given mesh (until the residual stops
    decreasing) before mesh refinement starts. Returns (solution, total Newton count).
    """
    niter, best = 0, np.inf
    with np.errstate(divide="ignore", invalid="ignore", over="ignore"):
        for _ in range(rounds):
            sol = solve_bvp(prob.fun, prob.bc, tau, y, p=p, tol=tol, bc_tol=tol, max_nodes=tau.size)
            niter += sol.niter
            if sol.status != 1:
                return sol, niter
            y, p, res = sol.y, sol.p, float(np.max(sol.rms_residuals))
            if not res < 0.5 * best:
                break
            best = res
        sol = solve_bvp(prob.fun, prob.bc, tau, y, p=p, tol=tol, bc_tol=tol, max_nodes=max_nodes)
    return sol, niter + sol.niter


def solve_scipy(
    *,
    la=1.0,
    zeta=0.0,
    zeta_c=0.0,
    zeta_n=0.0,
    zeta_cn=0.0,
    zeta0=0.0,
    zeta_c0=0.0,
    zeta_n0=0.0,
    zeta_cn0=0.0,
    profile="step",
    width=0.005,
    volume="free",
    K=1000.0,
    lc=0.1,
    tol=1e-6,
    max_nodes=100000,
    guess=None,
    n_sample=None,
):
    """Solve for the steady shape of one scene with scipy's solve_bvp.

    Activities are jumps (zeta, zeta_c, zeta_n, zeta_cn) in the active region s0 < la pi
    on top of backgrounds (zeta0, ...). `profile` is "step" (la = 1: homogeneous),
    "sigmoid" (chi = f(s0, la pi, width pi)) or "gaussian" (the authors' pair of Gaussians
    of width la at the poles, in s0); `volume` is "free" (P = 0) or "fixed"
    (V = 4 pi / 3). `guess` is a previous result dict used as warm start (its solution is
    remapped onto this scene's layout); by default the unit sphere (with the fixed-sphere
    nematic profile for nematic scenes) is used. solve_bvp runs with tol = bc_tol = tol.

    Returns a dict with status, success, message, L, L1, P, fc, W0, WL (None where the
    unknown does not exist; P = 0 for free volume), niter, nodes, sol (the solve_bvp
    result), names (state layout) and, when n_sample is given, profiles s, x, z, psi, C,
    Css, Cpp, tss, tns, q, s0, u on n_sample points uniform in s.
    """
    scene = dict(
        la=la,
        zeta=zeta,
        zeta_c=zeta_c,
        zeta_n=zeta_n,
        zeta_cn=zeta_cn,
        zeta0=zeta0,
        zeta_c0=zeta_c0,
        zeta_n0=zeta_n0,
        zeta_cn0=zeta_cn0,
        profile=profile,
        width=width,
        volume=volume,
        K=K,
        lc=lc,
    )
    prob = _Problem(scene)
    tau, y, p = prob.initial(guess)
    sol, niter = _solve(prob, tau, y, p, tol, max_nodes)
    par = dict(zip(prob.pnames, map(float, sol.p), strict=True))
    res = dict(
        status=int(sol.status),
        success=bool(sol.success),
        message=sol.message,
        L=par["L"],
        L1=par.get("L1"),
        P=par.get("P", 0.0),
        fc=par["fc"],
        W0=par.get("W0"),
        WL=par.get("WL"),
        niter=niter,
        nodes=int(sol.x.size),
        sol=sol,
        names=prob.names,
    )
    if n_sample:
        res.update(prob.sample(res, int(n_sample)))
    return res


def continuation(param, values, **scene):
    """Step `param` through `values`, warm-starting each solve from the last success.

    `scene` holds the other keyword arguments of `solve_scipy` (an initial `guess` may be
    among them). Returns the list of result dicts, one per value.
    """
    guess = scene.pop("guess", None)
    out = []
    for val in values:
        res = solve_scipy(**{**scene, param: val}, guess=guess)
        out.append(res)
        if res["success"]:
            guess = res
    return out
