"""`_config`: the process-wide settings made when the package is imported."""

import os
import subprocess
import sys

import pytest

PROBE = """
import ctypes, glob, os, sys
import epishell_jax, scipy
pkg = os.path.dirname(scipy.__file__)
libs = glob.glob(os.path.join(pkg, "..", "scipy.libs", "libscipy_openblas*.so*"))
if not libs:
    print("none")
else:
    print(ctypes.CDLL(libs[0]).scipy_openblas_get_num_threads())
"""


def _threads(env):
    out = subprocess.run(
        [sys.executable, "-c", PROBE], env=env, capture_output=True, text=True, check=True
    )
    return out.stdout.strip()


@pytest.mark.skipif(not sys.platform.startswith("linux"), reason="scipy's Linux wheel layout")
def test_scipy_openblas_runs_single_threaded_unless_the_user_chose():
    # jaxlib's CPU LAPACK kernels call scipy's OpenBLAS; its busy-waiting threads made two
    # processes side by side ~30x slower (see _config)
    env = {k: v for k, v in os.environ.items() if k != "OPENBLAS_NUM_THREADS"}
    got = _threads(env)
    if got == "none":
        pytest.skip("scipy without its bundled OpenBLAS")
    assert got == "1"
    if (os.cpu_count() or 1) > 1:
        assert _threads({**env, "OPENBLAS_NUM_THREADS": "2"}) == "2"


PINNED = """
import os, sys
import epishell_jax
from epishell_jax._distributed.pinning import pin_process
before = int(os.environ["JAX_NUM_CPU_DEVICES"])
pin_process(sorted(os.sched_getaffinity(0))[0])
import jax
print(before, jax.device_count())
"""


@pytest.mark.skipif(
    not hasattr(os, "sched_getaffinity") or len(os.sched_getaffinity(0)) < 2,
    reason="pinning needs Linux and two cores",
)
def test_a_process_pinned_to_one_core_gets_one_cpu_device():
    # a local cluster's worker inherits the parent's one device a core, then is pinned:
    # two devices on its one core would only take turns
    env = {
        k: v
        for k, v in os.environ.items()
        if k not in ("JAX_NUM_CPU_DEVICES", "EPISHELL_JAX_AUTO_CPU_DEVICES", "XLA_FLAGS")
    }
    out = subprocess.run(
        [sys.executable, "-c", PINNED], env=env, capture_output=True, text=True, check=True
    )
    cores = min(len(os.sched_getaffinity(0)), 8)
    assert out.stdout.split() == [str(cores), "1"]
