"""`kernel_jit`: `jax.jit` with the XLA options of this package's kernels.

On a CPU, XLA:CPU's newer "fusion emitters" (MLIR-generated loop fusions, jaxlib 0.10's
default) took ~25-30 % longer to compile the steady batch and the dynamics kernels than
the classic elemental emitters, and ran them no faster (the 16-scene steady batch ran
faster with the classic ones; the figures are in benchmarks/README.md). Our
kernels are many small fusions over 6- to 60-wide arrays, where code generation is
most of the compile time and vectorised loop code has little to gain. So every kernel
is compiled with the classic emitters, unless XLA_FLAGS already chooses
(`--xla_cpu_use_fusion_emitters=...`), and only where this jaxlib knows the option (it
is checked once, on a trivial program: an unknown option is an error at compile time).
The options go with each kernel, not into XLA_FLAGS, so that the user's own JAX
programs in the same process are compiled as they would be without this package.
"""

from __future__ import annotations

import functools

import jax

from .. import _config

#: XLA options of every kernel on a CPU
CPU_OPTIONS = {"xla_cpu_use_fusion_emitters": False}


@functools.lru_cache(maxsize=4)
def kernel_options(single_threaded: bool = False) -> dict | None:
    """The compile options of a kernel on the default backend (None off the CPU).
    `single_threaded`: also single-threaded Eigen products (kernels whose products are
    all tiny, where waking the other threads costs more than they compute)."""
    if jax.default_backend() != "cpu":
        return None
    flags = _config.xla_flags()
    opts = {k: v for k, v in CPU_OPTIONS.items() if k not in flags and _known(k, v)}
    if single_threaded and "xla_cpu_multi_thread_eigen" not in flags:
        opts["xla_cpu_multi_thread_eigen"] = False
    return opts or None


@functools.cache
def _known(name: str, value) -> bool:
    """Whether this jaxlib's XLA accepts the compile option `name`."""
    try:
        jax.jit(lambda x: x + 1.0, compiler_options={name: value}).lower(1.0).compile()
    except Exception:  # noqa: BLE001  (an unknown option: XLA says so in its own words)
        return False
    return True


def kernel_jit(fn, *, single_threaded: bool = False, **jit_kwargs) -> Kernel:
    """`fn` jitted (`jax.jit(fn, **jit_kwargs)`), compiled with `kernel_options` when it
    is a program of its own (build kernels lazily, at their first use: the options
    depend on JAX's backend)."""
    return Kernel(fn, kernel_options(single_threaded), jit_kwargs)


class Kernel:
    """A jitted kernel. Called on concrete arrays it is a program of its own, compiled
    with the options; called under a transformation (tracers among its arguments: inside
    a `jax.jit`, `grad` or `vmap` of the caller's), it is the plain jitted function, as
    JAX allows compile options only on top-level programs. `jit`: the plain one (for
    `jax.export`, whose modules carry no compile options)."""

    def __init__(self, fn, options: dict | None, jit_kwargs: dict):
        self.jit = jax.jit(fn, **jit_kwargs)
        self._top = jax.jit(fn, compiler_options=options, **jit_kwargs) if options else self.jit

    def __call__(self, *args, **kwargs):
        leaves = jax.tree.leaves((args, kwargs))
        if any(isinstance(x, jax.core.Tracer) for x in leaves):
            return self.jit(*args, **kwargs)
        return self._top(*args, **kwargs)

    def lower(self, *args, **kwargs):
        return self._top.lower(*args, **kwargs)

    def _cache_size(self) -> int:
        """How many compilations both jitted functions hold (as `jax.jit`'s)."""
        n = self._top._cache_size()
        return n if self._top is self.jit else n + self.jit._cache_size()


def plain_jit(fn):
    """The jitted function of a `Kernel` (anything else as it is)."""
    return fn.jit if isinstance(fn, Kernel) else fn
