"""The XLA options the package's kernels are compiled with (`_solver.compile`)."""

import jax
import pytest

from epishell_jax._solver import compile as C


def test_cpu_kernels_use_the_classic_emitters_and_unknown_options_are_left_out(monkeypatch):
    if jax.default_backend() != "cpu":
        pytest.skip("CPU options")
    assert C.kernel_options() == {"xla_cpu_use_fusion_emitters": False}
    assert C.kernel_options(True) == {
        "xla_cpu_use_fusion_emitters": False,
        "xla_cpu_multi_thread_eigen": False,
    }
    # an option this jaxlib does not know is not passed (it would fail every compile)
    assert not C._known("xla_cpu_no_such_option", False)
    # the user's XLA_FLAGS choose where they name the option
    monkeypatch.setattr(C._config, "xla_flags", lambda: "--xla_cpu_use_fusion_emitters=true")
    assert C.kernel_options.__wrapped__() is None


def test_a_kernel_runs_inside_the_callers_transformations():
    # compile options are allowed on top-level programs only: under the caller's jit
    # or grad the kernel is the plain jitted function
    f = C.kernel_jit(lambda x: x**3)
    assert float(f(2.0)) == 8.0
    assert float(jax.jit(f)(2.0)) == 8.0
    assert float(jax.jit(jax.grad(f))(2.0)) == 12.0
    assert float(jax.vmap(f)(jax.numpy.arange(3.0))[2]) == 8.0
