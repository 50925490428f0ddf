"""A long process stays below Linux's limit on memory mappings: past half of it, the
compiled kernels are released, and solves go on (from the persistent cache)."""

import sys

import numpy as np
import pytest

import epishell_jax as es
from epishell_jax._solver import exported, map_limit

pytestmark = pytest.mark.skipif(not sys.platform.startswith("linux"), reason="/proc")


def test_kernels_are_released_past_half_the_mapping_limit(monkeypatch):
    scene = es.Scene(la=0.3, zeta_c=4.0, volume="fixed")
    before = es.solve_steady(scene)
    count = map_limit._count()
    assert count > 1000  # XLA:CPU maps every fused kernel: thousands a solve kernel
    assert not map_limit.release_if_near_limit()  # far below the system's limit
    monkeypatch.setattr(map_limit, "_limit", lambda: 2 * count - 2)
    assert exported._loaded or not exported._folder()
    assert map_limit.release_if_near_limit()
    assert not exported._loaded
    assert map_limit._count() < count  # the executables were unmapped
    after = es.solve_steady(scene)  # compiled again (from the persistent cache)
    np.testing.assert_allclose(np.asarray(after.z), np.asarray(before.z), rtol=0, atol=1e-12)
