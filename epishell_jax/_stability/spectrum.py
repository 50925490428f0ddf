"""`stability`: the spectrum of the axisymmetric linearised shape dynamics at a steady
state, and its result `Spectrum`."""

from __future__ import annotations

import functools
from dataclasses import dataclass
from typing import TYPE_CHECKING

import jax.numpy as jnp
import numpy as np
import xarray as xr

from .._collocation.nematic import sphere_guess
from .._collocation.surface import SF
from .._io import tag, untag, write_netcdf_atomic
from .._model.equations import IDX
from .._model.scene import Scene
from .._results import RESULTS
from .linearise import linearisation_kernel, series_bases

if TYPE_CHECKING:  # imported at run time inside `stability` (an import cycle)
    from .._steady.state import SteadyState

#: relative size (against the largest |eigenvalue|) below which a growth rate counts as
#: zero when counting unstable modes
ZERO_RATE = 1e-8


@dataclass
class Spectrum:
    """Growth rates and modes of the axisymmetric (m = 0) linearised shape dynamics at a
    steady state (`stability`).

    - `eigenvalues`: (k,) complex growth rates in units of the paper's time scale
      eta R0^2 / kappa, sorted by real part, descending. The gauge and constraint modes
      (axial translation; the volume for a fixed-volume scene) are removed.
    - `s`: (N+1,) the nodes' arclength; `x`, `z`: the steady meridian there.
    - `h`, `w`: (k, N+1) each mode's normal and tangential displacement of the material
      points (n points outward; each mode scaled to max(|h|, |w|) = 1, h >= 0 where
      |h| is largest; the real part for a complex pair); `q`: (k, N+1) the order
      parameter's change along the mode (nematic scenes; q relaxes instantaneously,
      so it has no rates of its own), else None.
    - `residual`: max |v| of the steady shape on the dynamics' nodes (the discretisation
      level of the linearisation point); `nodes`, `n_series`: the resolution.
    """

    scene: Scene
    eigenvalues: np.ndarray
    s: np.ndarray
    x: np.ndarray
    z: np.ndarray
    h: np.ndarray
    w: np.ndarray
    q: np.ndarray | None
    residual: float
    nodes: int
    n_series: int

    @property
    def n_unstable(self) -> int:
        """The number of growth rates with a positive real part (above rounding)."""
        scale = float(np.max(np.abs(self.eigenvalues))) if self.eigenvalues.size else 1.0
        return int(np.sum(self.eigenvalues.real > ZERO_RATE * max(scale, 1.0)))

    @property
    def stable(self) -> bool:
        return self.n_unstable == 0

    @property
    def leading(self) -> complex:
        """The growth rate with the largest real part."""
        return complex(self.eigenvalues[0])

    def summary(self) -> dict:
        lead = self.eigenvalues[:3]
        return dict(
            stable=self.stable,
            n_unstable=self.n_unstable,
            leading=[complex(v).real for v in lead],
            leading_imag=[complex(v).imag for v in lead],
            modes=int(self.eigenvalues.size),
            nodes=self.nodes,
            n_series=self.n_series,
            residual=self.residual,
        )

    def to_xarray(self) -> xr.Dataset:
        """Dims (mode, node): growth_rate (real and imag parts), h, w (and q)."""
        data = {
            "growth_rate": (("mode",), self.eigenvalues.real),
            "growth_rate_imag": (("mode",), self.eigenvalues.imag),
            "s": (("node",), self.s),
            "x": (("node",), self.x),
            "z": (("node",), self.z),
            "h": (("mode", "node"), self.h),
            "w": (("mode", "node"), self.w),
        }
        if self.q is not None:
            data["q"] = (("mode", "node"), self.q)
        meta = dict(
            residual=self.residual,
            nodes=self.nodes,
            n_series=self.n_series,
            n_unstable=self.n_unstable,
        )
        return tag(xr.Dataset(data), "Spectrum", self.scene, meta)

    def to_netcdf(self, path) -> None:
        write_netcdf_atomic(self.to_xarray(), path)

    @classmethod
    def from_xarray(cls, ds: xr.Dataset) -> Spectrum:
        scene, meta = untag(ds, "Spectrum")
        v = lambda k: np.asarray(ds[k].values)
        return cls(
            scene=scene,
            eigenvalues=v("growth_rate") + 1j * v("growth_rate_imag"),
            s=v("s"),
            x=v("x"),
            z=v("z"),
            h=v("h"),
            w=v("w"),
            q=v("q") if "q" in ds else None,
            residual=float(meta["residual"]),
            nodes=int(meta["nodes"]),
            n_series=int(meta["n_series"]),
        )

    def plot(self, modes: int = 3, amplitude: float = 0.15, ax=None):
        """The steady shape and the leading `modes` displacements on it (`plot.modes`)."""
        from .. import plot

        return plot.modes(self, modes=modes, amplitude=amplitude, ax=ax)


@functools.lru_cache(maxsize=16)
def _projectors(nodes: int, n: int):
    """The series bases (`series_bases`) at `nodes` nodes uniform in s, which depend on
    s / L only, and their pseudo-inverses (least squares at the nodes); read-only."""
    t = np.linspace(0.0, 1.0, nodes)
    Bh, Bw = (np.asarray(b) for b in series_bases(jnp.asarray(t), n))
    out = (Bh, Bw, np.linalg.pinv(Bh), np.linalg.pinv(Bw))
    for a in out:
        a.flags.writeable = False
    return out


def check_resolution(n, nodes) -> int:
    """The series length (None: 32) and node count of `stability`, checked."""
    n = 32 if n is None else n
    if isinstance(n, bool) or not isinstance(n, int) or not 2 <= n <= 256:
        raise ValueError(f"n must be an integer in [2, 256], got {n!r}")
    if isinstance(nodes, bool) or not isinstance(nodes, int) or nodes < 2 * n + 1:
        raise ValueError(f"nodes must be an integer >= 2 n + 1 = {2 * n + 1}, got {nodes!r}")
    return n


def stability(state: SteadyState, *, n: int | None = None, nodes: int = 129) -> Spectrum:
    """The spectrum of the axisymmetric (m = 0) linearisation of the shape dynamics at a
    steady state.

    The dynamics (`evolve`) moves the material points with the velocity that the
    velocity BVP gives for the current shape; at a steady state it vanishes, and a small
    displacement (normal h, tangential w) grows at the rates of J, the derivative of that
    velocity with respect to the displacement (`jax.jvp` through the velocity solve, and
    through the nematic solve for nematic scenes). J is taken on a cosine series for h
    and a sine series for w in s / L (`n` terms each), whose members satisfy the pole
    conditions. The axial translation (a zero rate) is removed by holding the centroid,
    and for a fixed-volume scene the volume (conserved by every velocity) by holding it.

    Only axisymmetric perturbations are in this model: modes with an azimuthal number
    m != 0 are outside it, so `stable` means stable against axisymmetric perturbations.

    Arguments:
        state: a converged, single `SteadyState` of a smooth scene (the profiles the
            dynamics takes: 'sigmoid', 'gaussian', 'sigmoids', or 'step' with la = 1).
            Converged: successful, or `tolerance_not_met` (its shape is a solution;
            the spectrum's own resolution is `n` and `nodes`).
        n: terms of each series (None: 32); the returned modes number 2 n + 1 minus the
            removed ones.
        nodes: the dynamics' nodes on which the velocity is solved (uniform in s).

    Returns: a `Spectrum`.
    """
    from .._dynamics.evolve import check_dynamics_values, surface_from_steady
    from .._steady.state import SteadyState

    if not isinstance(state, SteadyState):
        raise ValueError(f"state must be a SteadyState, got {type(state).__name__}")
    if state.batched:
        raise ValueError("state: a single steady state (index a batch: state[i])")
    if state.result not in (RESULTS.successful, RESULTS.tolerance_not_met):
        raise ValueError(f"state: a converged steady state is needed ({state.message})")
    if state.kind.split:
        raise ValueError(
            "state.scene.profile: the stability of a step profile with la < 1 is not "
            "defined on the dynamics' smooth surfaces; use 'sigmoid' or 'gaussian'"
        )
    n = check_resolution(n, nodes)
    sv = np.asarray(state.scene.values())
    kind = state.kind
    check_dynamics_values(kind, sv, "state.scene")
    surf = surface_from_steady(state, nodes)
    s = np.asarray(surf.s)
    if kind.nematic:
        q0, w0 = (jnp.asarray(a) for a in sphere_guess(s, float(sv[IDX["lc"]])))
    else:
        q0 = w0 = jnp.zeros(nodes)
    kernel = linearisation_kernel(kind, nodes, n)
    cols, base = kernel(surf.s, surf.y, jnp.asarray(sv), q0, w0)
    vn, vs, q, dV, dz = (np.asarray(c) for c in cols)
    Bh, Bw, pinv_h, pinv_w = _projectors(nodes, n)
    # the images projected back onto the series (least squares at the nodes): J in
    # series coordinates
    Jr = np.vstack([pinv_h @ vn.T, pinv_w @ vs.T])
    # the displacements that keep the centroid (and the volume): J maps into them, and
    # off them lie the translation (rate 0) and the volume change (fixed volume: rate 0)
    G = np.vstack([dz, dV]) if kind.fixed_volume else dz[None]
    keep = np.linalg.svd(G)[2][G.shape[0] :].T
    lam, vec = np.linalg.eig(keep.T @ Jr @ keep)
    order = np.lexsort((-lam.imag, -lam.real))
    lam, a = lam[order], keep @ vec[:, order]
    h = (Bh @ a[: n + 1]).T
    w = (Bw @ a[n + 1 :]).T
    qm = (q.T @ a).T if kind.nematic else None
    # real modes for real rates; each scaled to max(|h|, |w|) = 1, the largest |h| >= 0
    scale = np.max(np.abs(np.concatenate([h, w], axis=1)), axis=1)
    k = np.argmax(np.abs(h), axis=1)
    phase = h[np.arange(h.shape[0]), k]
    phase = np.where(np.abs(phase) > 0, phase / np.abs(phase), 1.0) * scale
    h, w = (h.T / phase).T, (w.T / phase).T
    if qm is not None:
        qm = (qm.T / phase).T
    y = np.asarray(surf.y)
    return Spectrum(
        scene=state.scene,
        eigenvalues=lam,
        s=s,
        x=y[:, SF["x"]],
        z=y[:, SF["z"]],
        h=h.real,
        w=w.real,
        q=None if qm is None else qm.real,
        residual=float(max(np.max(np.abs(base[0])), np.max(np.abs(base[1])))),
        nodes=nodes,
        n_series=n,
    )
