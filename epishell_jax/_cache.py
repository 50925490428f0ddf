"""JAX configuration: float64 and the persistent compilation cache."""

from __future__ import annotations

import os

import jax


def configure(cache_dir: str | None = None) -> None:
    """Enable float64 and JAX's persistent compilation cache (EPISHELL_JAX_CACHE or
    ~/.cache/epishell_jax/jax)."""
    jax.config.update("jax_enable_x64", True)
    d = cache_dir or os.environ.get("EPISHELL_JAX_CACHE") or os.path.join(
        os.path.expanduser("~"), ".cache", "epishell_jax", "jax")
    try:
        os.makedirs(d, exist_ok=True)
        jax.config.update("jax_compilation_cache_dir", d)
        jax.config.update("jax_persistent_cache_min_compile_time_secs", 0.5)
        jax.config.update("jax_persistent_cache_min_entry_size_bytes", 0)
    except OSError:  # read-only home: run without the persistent cache
        pass
