"""The LAPACK guard that lets a batched `evolve` use several CPU devices
(`_solver/lapack_guard.py`), and the lane layout it chooses."""

import os
import subprocess
import sys
import textwrap

import numpy as np
import pytest

from epishell_jax._solver.lapack_guard import MIN_WORK_PER_TASK, call_work, runs_inline


def _call(target, *types):
    operands = ", ".join(f"tensor<{t}xf64>" for t in types)
    attrs = "{api_version = 4 : i32}"
    return f"%0 = stablehlo.custom_call @{target}(%a) {attrs} : ({operands}) -> (tensor<1xf64>)\n"


def test_jaxlib_cost_estimates():
    # jaxlib's per-matrix FLOP estimates (lapack_kernels.cc)
    assert call_work("lapack_dgetrf_ffi", [[128, 9, 9]]) == (128, 729)
    assert call_work("lapack_dgeqrf_ffi", [[63, 12, 6]]) == (63, 2 * 12 * 6 * 6 - 2 * 216 // 3)
    assert call_work("lapack_dorgqr_ffi", [[63, 12, 12], [63, 6]]) == (63, 2016)
    assert call_work("lapack_dtrsm_ffi", [[128, 9, 9], [128, 9, 4]]) == (128, 9 * 4 * 9)
    assert call_work("lapack_dgtsv_ffi", [[16, 129], [16, 129], [16, 129], [16, 129, 2]])[0] == 16


def test_a_batch_above_the_threshold_is_not_inline():
    # the default velocity solve's LU (128 intervals): 128 * 729 < 2e5, inline; 512 not
    assert 128 * 729 < MIN_WORK_PER_TASK <= 512 * 729
    assert runs_inline(_call("lapack_dgetrf_ffi", "128x9x9"))
    assert not runs_inline(_call("lapack_dgetrf_ffi", "512x9x9"))
    # unbatched calls always run inline, batched ones of unknown cost never count as such
    assert runs_inline(_call("lapack_dgtsv_ffi", "129", "129", "129", "129x2"))
    assert not runs_inline(_call("lapack_dgtsv_ffi", "4x129", "4x129", "4x129", "4x129x2"))
    assert not runs_inline(_call("lapack_dgesdd_ffi", "4x8x8"))
    assert runs_inline(_call("lapack_dgesdd_ffi", "60x60"))
    assert runs_inline("no lapack here")


_LANES = textwrap.dedent(
    """
    import numpy as np, jax, jax.numpy as jnp
    import epishell_jax as es
    import epishell_jax._dynamics.evolve as ev
    from epishell_jax._dynamics.options import EvolveOptions
    from epishell_jax._dynamics.stepping import StepState, strongly_typed
    from epishell_jax._collocation.surface import sphere_surface
    assert jax.device_count() == 2
    sc = es.stack_scenes([es.Scene(la=0.1, zeta_c=z, profile="sigmoid", volume="fixed")
                          for z in (30.0, 40.0)])
    sv = np.asarray(sc.values())
    for nodes in (129, 257):
        kopts = ev.kernel_options(EvolveOptions(nodes=nodes))
        st = [StepState.start(sphere_surface(jnp.asarray(ev.initial_nodes(sc.kind, sv[b],
              nodes))), 1e-4) for b in range(2)]
        state = strongly_typed(jax.tree.map(lambda *a: jnp.stack(a), *st))
        print(nodes, ev._lane_devices(sc.kind, kopts, state, sv))
    """
)


def test_the_default_mesh_runs_on_both_devices_and_a_finer_one_on_one():
    # 129 nodes: the largest call, 63 complete 12 x 6 QRs (orgqr 2016 FLOP each), is
    # inline; 257 nodes: 127 of them are not, so that kernel stays on one device
    env = dict(os.environ, JAX_NUM_CPU_DEVICES="2")
    out = subprocess.run(
        [sys.executable, "-c", _LANES], env=env, capture_output=True, text=True, timeout=600
    )
    assert out.returncode == 0, out.stderr[-2000:]
    lines = [ln.split() for ln in out.stdout.strip().splitlines()]
    assert lines == [["129", "2"], ["257", "1"]]


@pytest.mark.parametrize("chosen", [False, True])
def test_steady_lanes_shard_only_over_devices_the_user_asked_for(monkeypatch, chosen):
    import jax

    from epishell_jax import _config
    from epishell_jax._solver import sharding

    monkeypatch.setattr(_config, "_auto_cpu_devices", not chosen)
    place, padded = sharding.lane_sharding(3)
    if chosen and jax.device_count() > 1:
        assert place is not None and padded % jax.device_count() == 0
        assert np.asarray(place(np.arange(3.0)))[:3].tolist() == [0.0, 1.0, 2.0]
    else:
        assert place is None and padded == 3
