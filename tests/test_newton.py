"""The damped Newton solver (`_newton.DampedNewton`) at the rounding floor and where no
root exists."""

import jax
import jax.numpy as jnp
import optimistix as optx

from epishell_jax._solver.newton import DampedNewton, newton_solve


class _Dense:
    """A factored Jacobian as `DampedNewton` takes it: op.solve(b) = J^-1 b."""

    def __init__(self, J):
        self.J = J

    def solve(self, b):
        return jnp.linalg.solve(self.J, b)


jax.tree_util.register_pytree_node(_Dense, lambda d: ((d.J,), None), lambda _, c: _Dense(*c))


def _solve(residual, y0, tol):
    lin = lambda y, a: (residual(y, a), _Dense(jax.jacfwd(residual)(y, a)))
    return newton_solve(residual, lin, y0, None, rtol=tol, atol=tol, max_steps=60)


def _noisy(y, _):
    """x^2 = 2, y = 3 with a deterministic 'rounding' noise of 3e-13 in the residual
    (a function of y, as real rounding is): the correction cannot fall below ~1e-13."""
    root = jnp.array([jnp.sqrt(2.0), 3.0])
    noise = 3e-13 * jnp.sin(1e13 * (jax.lax.stop_gradient(y) - root))
    return jnp.array([y[0] ** 2 - 2.0, y[1] - 3.0]) + noise


def test_a_tolerance_below_the_rounding_floor_ends_converged():
    # tolerance 1e-15: below the floor; the monotonicity test compares noise with noise.
    sol = _solve(_noisy, jnp.array([1.0, 1.0]), 1e-15)
    assert sol.result == optx.RESULTS.successful
    err = jnp.max(jnp.abs(sol.value - jnp.array([jnp.sqrt(2.0), 3.0])))
    assert err < 10 * DampedNewton.stall
    assert int(sol.stats["num_steps"]) < 30


def test_no_root_still_fails():
    # x^2 + 1 = 0 has no real root: the corrections never become small, so the stall
    # rule cannot claim convergence
    sol = _solve(lambda y, _: jnp.array([y[0] ** 2 + 1.0]), jnp.array([0.5]), 1e-12)
    assert sol.result != optx.RESULTS.successful
