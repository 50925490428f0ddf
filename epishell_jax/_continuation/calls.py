"""The kernel calls of the continuation driver (a mixin of `Driver`): one attempt for
a stack of lanes, on the package's CPU devices where that is safe, else on one device
or the user's sharding, through the kernels' stored exports; and how many lanes a call
carries once most lanes have finished."""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np

from .._solver import exported as _exported
from .._solver.sharding import guarded_call, lanes_mode, package_devices, padded_lanes, put_lanes
from .corrector import sharded_step_kernel, step_kernel

#: batches of at least this many lanes narrow their kernel calls as lanes finish, to
#: one lane where a call's lanes run one after the other (`lanes_mode` "map", CPUs);
#: vectorised ("vmap", GPUs), where a call costs far less than its width, batches of
#: at least SHRINK_MIN_VMAP lanes, to two
SHRINK_MIN = 2
SHRINK_MIN_VMAP = 8
#: what compiling the attempt kernel for one more call width costs, s (its first call
#: from an empty cache on a 2-core CPU: 22.6 s for 2 lanes, 23.1 s for 4, isotropic
#: bending on 8 steps)
COMPILE_COST_S = 22.0
#: the widths (tag, lanes) called in this process, and the seconds that the padding
#: lanes of wider calls cost while a narrower one was not compiled
_called: set = set()
_padding_cost: dict = {}


class KernelCalls:
    """Methods of `Driver` that call the attempt kernel (they use its state: kind, M,
    pidx, opts, place)."""

    def _kernel(self, steps):
        return step_kernel(self.kind, self.M, steps, self.pidx, self.opts.max_iter)

    def _call(self, steps, args, mesh):
        """One kernel call on the lane-stacked numpy `args` and `mesh`: over the
        package's CPU devices where that is safe (`_sharded`), else on one device, or
        on the user's sharding. Through the kernel's stored export where there is one
        (no tracing in a fresh process)."""
        extrap = np.asarray(self.opts.extrapolate)
        tol = np.asarray(self._newton_tol, dtype=np.float64)
        if self.place is not None:
            put = self.place
            kern = self._kernel(steps)
            mesh_put = {k: put(v) for k, v in mesh.items()}
            return kern(*[put(a) for a in args], mesh_put, extrap, tol)
        sharded = self._sharded(steps, args, mesh, extrap, tol)
        if sharded is not None:
            return sharded
        kern = self._kernel(steps)
        call = [*[jnp.asarray(a) for a in args], {k: jnp.asarray(v) for k, v in mesh.items()}]
        call += [extrap, tol]
        entry = _exported.load(self._tag(steps), (call[0], call[5], call[6]), lambda: (kern, call))
        return (entry.call if entry is not None else kern)(*call)

    def _width(self, live: int, steps: int, b: int) -> tuple[int, int]:
        """(lanes of the next call, the narrower width it would take) for `live` live
        lanes on `steps`, one of them lane `b`.

        The full batch, or the power of two >= `live` where that is narrower (a batch of
        >= SHRINK_MIN lanes; vectorised, >= SHRINK_MIN_VMAP lanes and at least 2): a
        call costs about its width (on a CPU the lanes of a call run one after the
        other, `lanes_mode`; here 3.5 ms + 4 ms a lane), and without it the lanes that
        outlive the others carry the finished ones' idle copies to the end (16
        free-volume bending lanes to zeta_c 15, 60 steps: 42.2 s -> 21.0 s, the same
        rows; a cluster's 3-lane chunk as long as its last lane runs alone). Never with
        sharding (fixed shards). A width not yet compiled is taken only once the padding lanes
        have cost as much as its compilation (COMPILE_COST_S; the rule of renting
        until the rent paid equals the price, which never costs more than twice the
        better choice made in hindsight): a short tail keeps the full width, and a
        first diagram compiles one kernel instead of one a width."""
        full = self.pad_to
        mapped = lanes_mode() == "map"
        narrow = max(1 if mapped else 2, 1 << (live - 1).bit_length())
        smallest = SHRINK_MIN if mapped else SHRINK_MIN_VMAP
        if self.place is not None or full < smallest or narrow >= full:
            return full, full
        key = (self._tag(steps), narrow)
        if key in _called or _padding_cost.get(key, 0.0) >= COMPILE_COST_S:
            return narrow, narrow
        if self._stored(steps, narrow, b):
            _called.add(key)
            return narrow, narrow
        return full, narrow

    def _charge_padding(self, steps, width, narrow, seconds) -> None:
        """Record a call of `width` lanes that took `seconds` (`narrow`: the width it
        would have taken had that kernel been compiled)."""
        _called.add((self._tag(steps), width))
        if narrow < width:
            key = (self._tag(steps), narrow)
            _padding_cost[key] = _padding_cost.get(key, 0.0) + seconds * (1 - narrow / width)

    def _stored(self, steps, width, b) -> bool:
        """Whether the kernel for calls of `width` lanes on `steps` is a stored export
        (compiled into the persistent cache when it was stored), for the devices such
        a call would use."""

        def key_args(rows):
            lanes = lambda a: jax.ShapeDtypeStruct((rows, *np.shape(a)), np.asarray(a).dtype)
            mesh = self._mesh_np(b, steps)
            u = np.asarray(self.lanes[b].u, dtype=float)
            return (lanes(u), lanes(self.sv[b]), {k: lanes(v) for k, v in mesh.items()})

        n_dev = package_devices(width)
        if n_dev > 1:
            if _exported.stored(
                self._sharded_tag(steps, n_dev), key_args(padded_lanes(width, n_dev))
            ):
                return True
        return _exported.stored(self._tag(steps), key_args(width))

    def _tag(self, steps) -> str:
        """The stored export's tag of the one-device attempt kernel (one for every
        Newton tolerance: it is an argument)."""
        return f"step|{self.kind}|{self.M}|{steps}|{self.pidx}|{self.opts.max_iter}"

    def _sharded_tag(self, steps, n_dev) -> str:
        """The stored export's tag of the attempt kernel shard-mapped over `n_dev`."""
        return f"{self._tag(steps)}|devices{n_dev}"

    def _sharded(self, steps, args, mesh, extrap, tol):
        """The call through `sharded_step_kernel` over the package's CPU devices (the
        lanes padded to a multiple of their count, the padding dropped again), or None
        where there is one device or a LAPACK call of it could block (`lapack_guard`)."""
        width = len(args[0])
        n_dev = package_devices(width)
        if n_dev < 2:
            return None
        o = self.opts
        kern = sharded_step_kernel(self.kind, self.M, steps, self.pidx, o.max_iter, n_dev)
        call = [*put_lanes([*args, mesh], n_dev, padded_lanes(width, n_dev)), extrap, tol]
        run = guarded_call(self._sharded_tag(steps, n_dev), (call[0], call[5], call[6]), kern, call)
        if run is None:
            return None
        return {k: np.asarray(v)[:width] for k, v in run().items()}
