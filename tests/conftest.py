import os

import jax
import pytest

os.environ.setdefault(
    "EPISHELL_JAX_CACHE", os.path.join(os.path.dirname(__file__), "..", ".jax_cache")
)
jax.config.update("jax_enable_x64", True)
jax.config.update("jax_numpy_dtype_promotion", "strict")

import epishell_jax as es  # noqa: E402  (configures the persistent compilation cache)


@pytest.fixture(scope="session")
def sphere():
    return es.solve_steady(es.Scene(), rtol=1e-11)


@pytest.fixture(scope="session")
def nematic_bending_steady():
    """la = 1, zeta_cn = -2, free volume, rtol 1e-9 (the q comparison of
    test_solve_nematic needs the steady q to ~1e-10): shared by the nematic field tests
    and the nematic dynamics tests."""
    return es.solve_steady(es.Scene(zeta_cn=-2.0), rtol=1e-9)


@pytest.fixture(autouse=True, scope="module")
def _release_compiled_kernels():
    """Free compiled executables after each test module: XLA:CPU maps each one into
    memory, and a long session of distinct kernels can exhaust vm.max_map_count (seen as
    an abort inside the compiler). Reloads come from the persistent cache."""
    yield
    import gc

    from epishell_jax._steady import kernel as _steady

    _steady._kernel.cache_clear()
    jax.clear_caches()
    gc.collect()
