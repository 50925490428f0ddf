"""XLA:CPU deadlock between concurrent batched LAPACK calls (see epishell_jax._config).

Without the flag that `import epishell_jax` sets, the program below (two independent
batched LU solves in one jitted function) hung in every one of 3 runs here within its
first 10 calls (2 cores, jaxlib 0.10.2), at 0 % CPU; with it, 300 calls take ~2 s."""

import os
import subprocess
import sys

PROGRAM = """
import os
import epishell_jax  # sets XLA_FLAGS before the backend starts
import jax, jax.numpy as jnp
assert "concurrency_optimized_scheduler=false" in os.environ["XLA_FLAGS"]

@jax.jit
def f(A, B, b):
    return jnp.linalg.solve(A, b).sum() + jnp.linalg.solve(B, b).sum()

k = jax.random.split(jax.random.PRNGKey(0), 3)
A = jax.random.normal(k[0], (4, 200, 200))
B = jax.random.normal(k[1], (4, 200, 200))
b = jax.random.normal(k[2], (4, 200, 1))
for i in range(300):
    float(f(A + i, B, b))
print("finished")
"""


def test_batched_lapack_pair_does_not_deadlock():
    env = {k: v for k, v in os.environ.items() if k != "XLA_FLAGS"}
    out = subprocess.run(
        [sys.executable, "-c", PROGRAM], env=env, capture_output=True, text=True, timeout=300
    )
    assert out.returncode == 0, out.stderr[-2000:]
    assert "finished" in out.stdout


def test_user_choice_is_kept():
    env = dict(os.environ, XLA_FLAGS="--xla_cpu_enable_concurrency_optimized_scheduler=true")
    code = "import os, epishell_jax; print(os.environ['XLA_FLAGS'])"
    out = subprocess.run(
        [sys.executable, "-c", code],
        env=env,
        capture_output=True,
        text=True,
        timeout=300,
        check=True,
    )
    assert out.stdout.strip() == "--xla_cpu_enable_concurrency_optimized_scheduler=true"
