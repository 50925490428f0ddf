import os

import jax
import pytest

os.environ.setdefault("EPISHELL_JAX_CACHE", os.path.join(os.path.dirname(__file__), "..",
                                                         ".jax_cache"))
jax.config.update("jax_enable_x64", True)
jax.config.update("jax_numpy_dtype_promotion", "strict")

import epishell_jax as es  # noqa: E402  (configures the persistent compilation cache)


@pytest.fixture(scope="session")
def sphere():
    return es.solve_steady(es.Scene(), rtol=1e-11)
