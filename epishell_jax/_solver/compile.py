"""`kernel_jit`: `jax.jit` with the XLA options of this package's kernels.

On a CPU, XLA:CPU's newer "fusion emitters" (MLIR-generated loop fusions, jaxlib 0.10's
default) took ~25-30 % longer to compile the steady batch and the dynamics kernels than
the classic elemental emitters, and ran them no faster (the 16-scene steady batch ran
faster with the classic ones; measured in benchmarks/README.md, "Session 27"). Our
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


def kernel_jit(fn, *, single_threaded: bool = False, **jit_kwargs):
    """`jax.jit(fn, **jit_kwargs)` compiled with `kernel_options` (build kernels lazily,
    at their first use: the options depend on JAX's backend)."""
    return jax.jit(fn, compiler_options=kernel_options(single_threaded), **jit_kwargs)
