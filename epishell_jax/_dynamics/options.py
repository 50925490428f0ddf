"""`EvolveOptions`: how `evolve` steps a shell (validated when made; `evolve`'s keywords
override its fields)."""

from __future__ import annotations

import dataclasses
import math

from .._options import positive, positive_int

#: the events that may end a run
STOP_EVENTS = ("relaxed", "neck", "self_contact")
#: the time-stepping schemes
SCHEMES = ("rkc", "doubling")


@dataclasses.dataclass(frozen=True)
class EvolveOptions:
    """Options of `evolve` (`evolve(scene, t_end=..., options=...)`).

    - `scheme`: "rkc" (default: second-order Runge-Kutta-Chebyshev steps, `rkc.py`,
      whose stages lift the explicit stability limit dt < 2 / lambda that holds the
      Euler pair at ~4.5e-4 through most of a relaxation; Fig. Bending h relaxes in 817
      velocity solves against 2425) or "doubling" (the paper's Euler pair with step
      doubling, `doubling.py`).
    - `tol_t`: tolerance on the paper's step error eps_t (relative, in x, z and
      d_s C_k^k): of the step's RKC error estimate, or, for "doubling", of the Euler
      pair (with `extrapolate` the returned state is second order and more accurate
      than that). Fig. Bending h relaxes to Delta_shape 1.0e-5 at the default 3e-4
      (RKC), 4e-6 for the extrapolated pair at 1e-3 and 4.5e-5 for the paper's Euler at
      1e-4. RKC at 1e-3 is ~1.4x cheaper still, but relaxes to 1.9e-5 and misses the
      paper's nematic bending relaxation to 2e-4 (3.1e-4; tests/test_dynamic_outcomes.py).
      `save_every`: interval between saved states (None: t_end / 50).
    - `stop`: the events that end a lane: "relaxed" (max |v_n| < `relax_tol` after the
      activity ramp), "neck" (neck radius < `neck_threshold`), "self_contact".
    - `nodes`: material nodes (collocation intervals + 1). The default 129, redistributed
      (`remesh`), resolves every dynamic outcome of the paper
      (tests/test_dynamic_outcomes.py); 65 is ~2x cheaper a step but under-resolves the
      sigmoid transition of some scenes (la = 0.3, zeta_c = 10 then stalls at
      max |v_n| ~ 3e-4 instead of relaxing). `dt0`, `dt_max`: first and
      largest time step. `max_steps`: most time steps.
    - `mu_t`, `sigma_t`: the time ramp of the activities (eq:profile_smooth_zetac).
    - `project_volume`: for fixed volume, restore V = V0 after each step.
    - `curvature`: "geometric" (C_k^k, d_s C_k^k, C_phi^phi re-derived from psi after
      each step) or "carried" (the paper's separate updates).
    - `extrapolate`: ("doubling") Richardson-extrapolate the two half steps (second
      order, at no extra cost; the same stability interval as Euler).
    - `remesh`: a factor > 1 (redistribute the nodes when an interval holds more than
      `remesh` times, or less than 1 / `remesh` of, its share of the monitor), or None
      for material nodes throughout.
    """

    scheme: str = "rkc"
    tol_t: float = 3e-4
    save_every: float | None = None
    stop: tuple[str, ...] = STOP_EVENTS
    nodes: int = 129
    dt0: float = 1e-4
    dt_max: float = 0.05
    relax_tol: float = 1e-4
    neck_threshold: float = 1e-2
    mu_t: float = 0.01
    sigma_t: float = 0.002
    max_steps: int = 200000
    project_volume: bool = True
    curvature: str = "geometric"
    extrapolate: bool = True
    remesh: float | None = 1.5

    def __post_init__(self):
        for name in ("tol_t", "dt0", "dt_max", "relax_tol", "neck_threshold", "mu_t", "sigma_t"):
            positive(name, getattr(self, name))
        if self.save_every is not None:
            positive("save_every", self.save_every)
        if isinstance(self.stop, str):
            object.__setattr__(self, "stop", (self.stop,))
        bad = [s for s in self.stop if s not in STOP_EVENTS]
        if bad:
            raise ValueError(f"stop: unknown events {bad}; allowed: {', '.join(STOP_EVENTS)}")
        object.__setattr__(self, "stop", tuple(self.stop))
        if isinstance(self.nodes, bool) or not isinstance(self.nodes, int) or self.nodes < 9:
            raise ValueError(f"nodes must be an integer >= 9, got {self.nodes!r}")
        positive_int("max_steps", self.max_steps)
        r = self.remesh
        if r is not None and (
            isinstance(r, bool) or not isinstance(r, int | float) or not math.isfinite(r) or r <= 1
        ):
            raise ValueError(f"remesh must be None or a finite factor > 1, got {r!r}")
        if self.scheme not in SCHEMES:
            raise ValueError(f"scheme must be one of {', '.join(SCHEMES)}, got {self.scheme!r}")
        if self.curvature not in ("geometric", "carried"):
            raise ValueError(f"curvature must be 'geometric' or 'carried', got {self.curvature!r}")

    def replace(self, **fields) -> EvolveOptions:
        return dataclasses.replace(self, **fields)
