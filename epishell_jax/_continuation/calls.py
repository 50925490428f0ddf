"""The kernel calls of the continuation driver (a mixin of `Driver`): one attempt for
a stack of lanes, on the package's CPU devices where that is safe, else on one device
or the user's sharding, through the kernels' stored exports."""

from __future__ import annotations

import jax.numpy as jnp
import numpy as np

from .._solver import exported as _exported
from .._solver.sharding import guarded_call, package_devices, padded_lanes, put_lanes
from .corrector import sharded_step_kernel, step_kernel


class KernelCalls:
    """Methods of `Driver` that call the attempt kernel (they use its state: kind, M,
    pidx, opts, place)."""

    def _kernel(self, steps):
        return step_kernel(
            self.kind, self.M, steps, self.pidx, self._newton_tol, self.opts.max_iter
        )

    def _call(self, steps, args, mesh):
        """One kernel call on the lane-stacked numpy `args` and `mesh`: over the
        package's CPU devices where that is safe (`_sharded`), else on one device, or
        on the user's sharding. Through the kernel's stored export where there is one
        (no tracing in a fresh process)."""
        extrap = np.asarray(self.opts.extrapolate)
        if self.place is not None:
            put = self.place
            kern = self._kernel(steps)
            return kern(*[put(a) for a in args], {k: put(v) for k, v in mesh.items()}, extrap)
        sharded = self._sharded(steps, args, mesh, extrap)
        if sharded is not None:
            return sharded
        kern = self._kernel(steps)
        call = [*[jnp.asarray(a) for a in args], {k: jnp.asarray(v) for k, v in mesh.items()}]
        call.append(extrap)
        entry = _exported.load(self._tag(steps), (call[0], call[5], call[6]), lambda: (kern, call))
        return (entry.call if entry is not None else kern)(*call)

    def _tag(self, steps) -> str:
        """The stored export's tag of the one-device attempt kernel."""
        o = self.opts
        return f"step|{self.kind}|{self.M}|{steps}|{self.pidx}|{self._newton_tol!r}|{o.max_iter}"

    def _sharded(self, steps, args, mesh, extrap):
        """The call through `sharded_step_kernel` over the package's CPU devices (the
        lanes padded to a multiple of their count, the padding dropped again), or None
        where there is one device or a LAPACK call of it could block (`lapack_guard`)."""
        width = len(args[0])
        n_dev = package_devices(width)
        if n_dev < 2:
            return None
        o = self.opts
        kern = sharded_step_kernel(
            self.kind, self.M, steps, self.pidx, self._newton_tol, o.max_iter, n_dev
        )
        call = [*put_lanes([*args, mesh], n_dev, padded_lanes(width, n_dev)), extrap]
        tag = f"{self._tag(steps)}|devices{n_dev}"
        run = guarded_call(tag, (call[0], call[5], call[6]), kern, call)
        if run is None:
            return None
        return {k: np.asarray(v)[:width] for k, v in run().items()}
