"""The physical scene: activity profiles, volume mode and material constants.

A `Scene` decides which terms a computation carries (its `Kind`): no nematic unknowns
when every nematic activity vanishes, no split interval unless the profile is a step with
la < 1, no pressure unknown for free volume. Validation happens eagerly, in Python, so
that bad input never reaches a compiled function.
"""

from __future__ import annotations

import functools
from dataclasses import dataclass
from typing import Literal

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np

PROFILES = ("step", "sigmoid", "gaussian", "sigmoids")
#: admissible number of coefficients of a free-form ("sigmoids") profile
COEFFICIENT_RANGE = (1, 64)
VOLUMES = ("free", "fixed")

#: the numeric fields of a Scene, in the order of `Scene.values()`
NUMERIC_FIELDS = (
    "la",
    "zeta",
    "zeta_c",
    "zeta_n",
    "zeta_cn",
    "zeta0",
    "zeta_c0",
    "zeta_n0",
    "zeta_cn0",
    "width",
    "K",
    "lc",
    "eta_b",
    "eta_cb",
    "eta_V",
)
_NEMATIC_FIELDS = ("zeta_n", "zeta_cn", "zeta_n0", "zeta_cn0")
#: every activity (jumps and backgrounds)
ACTIVITY_FIELDS = ("zeta", "zeta_c", "zeta_n", "zeta_cn", "zeta0", "zeta_c0", "zeta_n0", "zeta_cn0")


@dataclass(frozen=True)
class Kind:
    """The static structure of a scene: which unknowns and equations exist.

    Two scenes of the same kind share compiled code and can be stacked into one batch.
    """

    profile: str
    volume: str
    nematic: bool
    split: bool
    n_coefficients: int = 0  # free-form profile ("sigmoids"): size of the coefficient vector

    @property
    def fixed_volume(self) -> bool:
        return self.volume == "fixed"

    @property
    def smooth(self) -> bool:
        return self.profile != "step"


def _is_concrete(v) -> bool:
    return not isinstance(v, jax.core.Tracer)


def _check_value(name: str, v) -> None:
    if not _is_concrete(v):
        return
    arr = np.asarray(v, dtype=float)
    if not np.all(np.isfinite(arr)):
        raise ValueError(f"Scene.{name} must be finite, got {v!r}")


def _as_coefficients(c):
    """Lists and tuples become a float array (one pytree leaf); arrays pass unchanged."""
    if c is None or isinstance(c, jax.Array | np.ndarray):
        return c
    return np.asarray(c, dtype=float)


class _plain_method:
    """A method whose bound form is a plain `functools.partial`, not equinox's
    `BoundMethod` (an `equinox.Module` built on every attribute access: ~0.1 ms, which a
    warm solve paid several times). For methods nobody passes to `jax.jit` as PyTrees."""

    def __init__(self, f):
        self.f = f
        functools.update_wrapper(self, f)

    def __get__(self, obj, cls=None):
        return self.f if obj is None else functools.partial(self.f, obj)


def _memo(scene, name: str, make):
    """`make(scene)`, kept on a concrete scene (a Scene is immutable; a warm solve asks
    for its kind and values every call, ~0.3 ms of Python each time). Never kept for
    traced fields, nor when made inside a trace (under jit even a constant's jnp.asarray
    is a tracer): a tracer must not outlive its trace."""
    d = object.__getattribute__(scene, "__dict__")
    got = d.get(name)
    if got is None:
        got = make(scene)
        if not scene.is_traced() and not isinstance(got, jax.core.Tracer):
            object.__setattr__(scene, name, got)
    return got


class Scene(eqx.Module):
    """An initially spherical active shell (R0 = kappa = eta = 1).

    **Arguments** (all keyword):

    - `la`: size of the active region as a fraction la/L0 of the meridian, in (0, 1].
      The active region is the south-pole side, s0 < la L0 (eq:profile).
    - `zeta, zeta_c, zeta_n, zeta_cn`: jumps of the isotropic tension, isotropic bending
      moment, nematic tension and nematic bending moment in the active region.
    - `zeta0, zeta_c0, zeta_n0, zeta_cn0`: background (passive-region) values.
    - `profile`: "step" (eq:profile), "sigmoid" (eq:sigmoidal, f(s0, la L0, width L0)) or
      "gaussian" (the authors' antisymmetric pair of Gaussians of width la centred on the
      poles, evaluated on the reference arclength s0, so that the activity moves with the
      material; the authors' ode_smooth.m evaluates the same Gaussians on the deformed,
      normalised arclength s / L instead, which gives the same sphere but different
      deformed shapes).
      "sigmoids" is a free-form smooth profile chi(s0) = sum_k c_k f(s0, mu_k, L0 / 2N)
      of N sigmoids (eq:sigmoidal) centred at mu_k = (k + 1/2) L0 / N, with the
      coefficients c_k = `coefficients[k]` (la and width are not used).
    - `coefficients`: the N (1 <= N <= 64) coefficients of a "sigmoids" profile, a 1-D
      array (2-D, one row a scene, in a stacked batch); differentiable like the other
      numeric fields. Only for profile="sigmoids".
    - `width`: sigmoid width as a fraction of L0 (paper: sigma_s = 0.005 L0).
    - `volume`: "free" (P = 0 at steady state) or "fixed" (V = V0 = 4 pi / 3).
    - `K`: area modulus (default 1000), `lc`: nematic length (0.1).
    - `eta_b, eta_cb, eta_V`: bulk, bending and volume viscosities (dynamics only).
    - `nematic`: force (True) or forbid (False) the nematic field; by default it exists
      iff a nematic activity is nonzero.
    """

    la: float | jax.Array = 1.0
    zeta: float | jax.Array = 0.0
    zeta_c: float | jax.Array = 0.0
    zeta_n: float | jax.Array = 0.0
    zeta_cn: float | jax.Array = 0.0
    zeta0: float | jax.Array = 0.0
    zeta_c0: float | jax.Array = 0.0
    zeta_n0: float | jax.Array = 0.0
    zeta_cn0: float | jax.Array = 0.0
    width: float | jax.Array = 0.005
    K: float | jax.Array = 1000.0
    lc: float | jax.Array = 0.1
    eta_b: float | jax.Array = 1.0
    eta_cb: float | jax.Array = 1e-2
    eta_V: float | jax.Array = 1e-4
    coefficients: jax.Array | None = eqx.field(default=None, converter=_as_coefficients)
    profile: Literal["step", "sigmoid", "gaussian", "sigmoids"] = eqx.field(
        static=True, default="step"
    )
    volume: Literal["free", "fixed"] = eqx.field(static=True, default="free")
    nematic: bool | None = eqx.field(static=True, default=None)
    batched: bool = eqx.field(static=True, default=False)

    def __check_init__(self):
        if self.profile not in PROFILES:
            raise ValueError(f"Scene.profile must be one of {PROFILES}, got {self.profile!r}")
        if self.volume not in VOLUMES:
            raise ValueError(f"Scene.volume must be one of {VOLUMES}, got {self.volume!r}")
        for name in NUMERIC_FIELDS:
            _check_value(name, getattr(self, name))
        checks = {
            "la": (lambda a: np.all((a > 0) & (a <= 1)), "in (0, 1]"),
            "K": (lambda a: np.all(a > 0), "> 0"),
            "lc": (lambda a: np.all(a > 0), "> 0"),
            "width": (lambda a: np.all(a > 0), "> 0"),
            "eta_b": (lambda a: np.all(a >= 0), ">= 0"),
            "eta_cb": (lambda a: np.all(a >= 0), ">= 0"),
            "eta_V": (lambda a: np.all(a >= 0), ">= 0"),
        }
        for name, (ok, rng) in checks.items():
            v = getattr(self, name)
            if _is_concrete(v) and not ok(np.asarray(v, dtype=float)):
                raise ValueError(f"Scene.{name} must be {rng}, got {v!r}")
        self._check_coefficients()
        if self.nematic is False and self._has_nematic_activity():
            raise ValueError("Scene.nematic=False but a nematic activity is nonzero")
        self.kind  # noqa: B018  (the kind must be decidable)

    def _check_coefficients(self) -> None:
        c = self.coefficients
        if self.profile != "sigmoids":
            if c is not None:
                raise ValueError(
                    "Scene.coefficients is only used with profile='sigmoids', "
                    f"got profile={self.profile!r}"
                )
            return
        if c is None:
            raise ValueError("Scene.coefficients must be given for profile='sigmoids'")
        ndim = 2 if self.batched else 1
        lo, hi = COEFFICIENT_RANGE
        if np.ndim(c) != ndim or not (lo <= np.shape(c)[-1] <= hi):
            raise ValueError(
                f"Scene.coefficients must be a {ndim}-D array of {lo} to {hi} "
                f"coefficients (one row a scene in a batch), got shape "
                f"{np.shape(c)}"
            )
        _check_value("coefficients", c)

    def _has_nematic_activity(self) -> bool:
        for name in _NEMATIC_FIELDS:
            v = getattr(self, name)
            if not _is_concrete(v):
                # traced values (e.g. under jax.grad): the structure must be given
                return self.nematic is not False
            if np.any(np.asarray(v, dtype=float) != 0):
                return True
        return False

    @_plain_method
    def is_traced(self) -> bool:
        """Whether a numeric field is a tracer (under jit, grad, vmap)."""
        d = object.__getattribute__(self, "__dict__")
        return any(isinstance(d[f], jax.core.Tracer) for f in (*NUMERIC_FIELDS, "coefficients"))

    @property
    def kind(self) -> Kind:
        return _memo(self, "_kind", Scene._make_kind)

    def _make_kind(self) -> Kind:
        nematic = self.nematic if self.nematic is not None else self._has_nematic_activity()
        la = self.la
        if _is_concrete(la):
            full = bool(np.all(np.asarray(la, dtype=float) == 1.0))
            if not full and np.any(np.asarray(la, dtype=float) == 1.0):
                raise ValueError("Scene.la: a batch cannot mix la = 1 and la < 1 (other kinds)")
        else:
            full = False
        split = self.profile == "step" and not full
        n_coef = 0 if self.coefficients is None else int(np.shape(self.coefficients)[-1])
        return Kind(
            profile=self.profile,
            volume=self.volume,
            nematic=bool(nematic),
            split=split,
            n_coefficients=n_coef,
        )

    @_plain_method
    def values(self) -> jax.Array:
        """The numeric fields as one float64 array (..., len(NUMERIC_FIELDS) + N), the N
        coefficients of a "sigmoids" profile last."""
        return _memo(self, "_values", Scene._make_values)

    def _make_values(self) -> jax.Array:
        vals = [getattr(self, f) for f in NUMERIC_FIELDS]
        coef = self.coefficients
        # concrete fields: one host array and one transfer (not ~20 dispatched ops,
        # ~1.5 ms of a warm solve); traced ones stay in jnp
        traced = any(isinstance(x, jax.core.Tracer) for x in [*vals, coef])
        xp = jnp if traced else np
        v = xp.stack([xp.asarray(x, dtype=xp.float64) for x in vals], axis=-1)
        if coef is not None:
            v = xp.concatenate([v, xp.asarray(coef, dtype=xp.float64)], axis=-1)
        return jnp.asarray(v)

    def replace(self, **changes) -> Scene:
        """A copy with some fields changed (validated again)."""
        fields = {f: getattr(self, f) for f in NUMERIC_FIELDS}
        fields.update(profile=self.profile, volume=self.volume, nematic=self.nematic)
        fields["batched"] = self.batched
        fields["coefficients"] = self.coefficients
        fields.update(changes)
        return Scene(**fields)

    @property
    def batch_size(self) -> int | None:
        if not self.batched:
            return None
        return int(np.shape(self.la)[0])

    def __getitem__(self, i: int) -> Scene:
        if not self.batched:
            raise TypeError("only a stacked batch of scenes can be indexed")
        fields = {f: float(np.asarray(getattr(self, f))[i]) for f in NUMERIC_FIELDS}
        if self.coefficients is not None:
            fields["coefficients"] = np.asarray(self.coefficients)[i]
        return Scene(**fields, profile=self.profile, volume=self.volume, nematic=self.nematic)


def stack_scenes(scenes: list[Scene]) -> Scene:
    """Stack scenes of the same kind into one batched Scene (numeric fields become arrays).

    Raises `ValueError` if the scenes differ in kind (profile, volume mode, nematic field,
    split interval), since they would need different unknowns.
    """
    if len(scenes) == 0:
        raise ValueError("stack_scenes: need at least one scene")
    kinds = {s.kind for s in scenes}
    if len(kinds) != 1:
        raise ValueError(f"stack_scenes: scenes of different kinds cannot be stacked: {kinds}")
    kind = kinds.pop()
    fields = {f: np.array([float(getattr(s, f)) for s in scenes]) for f in NUMERIC_FIELDS}
    if kind.n_coefficients:
        fields["coefficients"] = np.stack([np.asarray(s.coefficients, float) for s in scenes])
    return Scene(
        **fields, profile=kind.profile, volume=kind.volume, nematic=kind.nematic, batched=True
    )
