"""The block elimination of the shooting Jacobian against dense linear algebra."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import epishell_jax as es
from epishell_jax._discretisation.mesh import MultipleShooting
from epishell_jax._discretisation.shooting import ShootingProblem
from epishell_jax._model.equations import Layout
from epishell_jax._solver.blocksolve import BlockSystem, dense, factor
from epishell_jax._steady.defaults import default_density
from epishell_jax._steady.guesses import sphere_guess
from epishell_jax._steady.kernel import mesh_arrays

SCENES = {
    "free": es.Scene(la=1.0, zeta_c=2.0),
    "fixed-split": es.Scene(la=0.3, zeta_c=3.0, volume="fixed"),
    "nematic-fixed-split": es.Scene(la=0.5, zeta_cn=-3.0, zeta_c=1.0, volume="fixed"),
}


def _problem(scene, M, steps=16):
    kind = scene.kind
    sv = scene.values()
    mcfg = MultipleShooting(segments=M, steps=steps)
    mesh = mcfg.build(kind.split, default_density(kind, np.asarray(sv)), fine_poles=kind.nematic)
    # the nematic kinds' pole regions are several shooting segments (`fine_poles`)
    prob = ShootingProblem(Layout(kind), mcfg.total(kind.nematic, kind.split), steps)
    z = sphere_guess(prob, np.asarray(sv), mesh)
    z = z + 1e-6 * np.random.default_rng(0).standard_normal(z.shape)
    return prob, jnp.asarray(z), sv, mesh_arrays(mesh)


def _agree(x, x_ref, J):
    """Both solutions of J x = r are within ~eps cond(J) of the exact one."""
    bound = 1e-13 * np.linalg.cond(J) * np.max(np.abs(x_ref))
    assert np.max(np.abs(x - x_ref)) <= bound


# M = 4 puts the split row at the meeting node, M = 6 just before it (the nematic
# system's modes grow like exp(l / lc): 4 segments of 16 RK4 steps overflow). The default
# run keeps two cases (every other test solves through the block elimination too).
SLOW = pytest.mark.slow


@pytest.mark.parametrize(
    ("name", "M"),
    [
        pytest.param("free", 4, marks=SLOW),
        pytest.param("free", 12, marks=SLOW),
        ("fixed-split", 4),
        pytest.param("fixed-split", 6, marks=SLOW),
        pytest.param("fixed-split", 12, marks=SLOW),
        pytest.param("nematic-fixed-split", 6, marks=SLOW),
        ("nematic-fixed-split", 12),
    ],
)
def test_blocks_are_the_jacobian_and_solve_like_dense(name, M):
    prob, z, sv, mesh = _problem(SCENES[name], M)
    M = prob.segments
    F, J, _ = prob.linearise(z, sv, mesh)
    F2, bs, _ = prob.linearise_blocks(z, sv, mesh)
    assert np.all(np.isfinite(F)) and np.all(np.isfinite(J))
    np.testing.assert_array_equal(np.asarray(F2), np.asarray(F))
    # the blocks are the entries of the dense Jacobian (the same derivatives, summed in
    # another order)
    J = np.asarray(J)
    np.testing.assert_allclose(np.asarray(dense(bs)), J, rtol=1e-13, atol=1e-13)
    rng = np.random.default_rng(1)
    r = rng.standard_normal(F.shape)
    x_dense = np.linalg.solve(J, r)
    for method in ("block", "dense"):
        x = np.asarray(factor(bs, method).solve(jnp.asarray(r)))
        backward = np.linalg.norm(J @ x - r) / (np.linalg.norm(J) * np.linalg.norm(x))
        assert backward < 1e-14
        _agree(x, x_dense, J)
    # one extra column and a bordering row: the continuation's augmented system
    e = rng.standard_normal((F.shape[0], 1))
    n = prob.n
    T = jnp.concatenate([bs.T, jnp.asarray(e[: (M - 1) * n].reshape(M - 1, n, 1))], 2)
    st = None if bs.split_t is None else jnp.concatenate([bs.split_t, jnp.asarray(e[-1])])
    bs2 = BlockSystem(
        C0=bs.C0, A=bs.A, D=bs.D, T=T, split_u=bs.split_u, split_t=st, ks=bs.ks, p=bs.p
    )
    c = rng.standard_normal(J.shape[1] + 1)
    Ja = np.concatenate([np.concatenate([J, e], 1), c[None]], 0)
    xa = np.linalg.solve(Ja, np.concatenate([r, [0.7]]))
    fac2 = factor(bs2, "block")
    for fac in (fac2, factor(bs2, "dense")):
        xb = np.asarray(fac.solve_bordered(jnp.asarray(r), jnp.asarray(c), 0.7))
        _agree(xb, xa, Ja)
    _, xn = fac2.null_and_particular(jnp.asarray(r))
    Jx = np.concatenate([J, e], 1)
    assert np.linalg.norm(Jx @ np.asarray(xn)) < 1e-12 * np.linalg.norm(Jx) * np.linalg.norm(xn)
    # the signed determinant of the augmented matrix (the branch-point test function)
    # without forming it: |det| as the dense LU's, and its sign up to one constant of
    # the sizes (the elimination's column order), the same for every bordering row
    ratios = []
    for cc in (c, -c, rng.standard_normal(c.shape)):
        sb, lb = (float(v) for v in fac2.bordered_slogdet(jnp.asarray(cc)))
        sd, ld = np.linalg.slogdet(np.concatenate([Jx, cc[None]], 0))
        assert abs(lb - ld) <= 1e-9 * max(1.0, abs(ld)), (lb, ld)
        ratios.append(sb * sd)
    assert ratios[0] == ratios[1] == ratios[2] and abs(ratios[0]) == 1.0


def test_det_sign_is_the_sign_of_the_determinant():
    """The LAPACK-free sign of det (of the orthogonal node factors, for the branch-point
    test function) against numpy, on orthogonal, general and permutation matrices."""
    from epishell_jax._solver.blocksolve import det_sign

    rng = np.random.default_rng(3)
    a = rng.standard_normal((64, 17, 17))
    q = np.linalg.qr(a)[0]
    q[::2, 0] *= -1  # half of them reflected: both signs
    perm = np.stack([np.eye(6)[rng.permutation(6)] for _ in range(20)])
    for m in (a, q, perm, -perm):
        got = np.asarray(det_sign(jnp.asarray(m)))
        np.testing.assert_array_equal(got, np.sign(np.linalg.det(m)))
    assert set(np.sign(np.linalg.det(q)).tolist()) == {-1.0, 1.0}


def test_bad_method():
    with pytest.raises(ValueError, match="method"):
        factor(None, "qr")


def test_block_elimination_is_stable_where_condensing_is_not():
    """Segment maps with modes growing and decaying like exp(+-12) (a long tube's l / R):
    the elimination's backward error stays at rounding level (as dense LU's), while
    shooting the unknowns forward through the maps (condensing) loses every digit."""
    rng = np.random.default_rng(3)
    n, p, M = 8, 2, 40
    growth = np.diag(np.exp(np.linspace(-12.0, 12.0, n)))
    A = []
    for _ in range(M - 2):
        Q1, _ = np.linalg.qr(rng.standard_normal((n, n)))
        Q2, _ = np.linalg.qr(rng.standard_normal((n, n)))
        A.append(Q1 @ growth @ Q2.T)
    bs = BlockSystem(
        C0=jnp.asarray(rng.standard_normal((n, 2))),
        A=jnp.asarray(np.array(A)),
        D=jnp.asarray(rng.standard_normal((n, 4))),
        T=jnp.asarray(rng.standard_normal((M - 1, n, p))),
        split_u=None,
        split_t=None,
        ks=-1,
        p=p,
    )
    J = np.asarray(dense(bs))
    assert J.shape[0] == J.shape[1] == p + 6 + (M - 2) * n
    F = rng.standard_normal(J.shape[0])
    x = np.asarray(jax.jit(lambda b, f: factor(b, "block").solve(f))(bs, jnp.asarray(F)))
    backward = np.linalg.norm(J @ x - F) / (np.linalg.norm(J) * np.linalg.norm(x))
    assert backward < 1e-14
    x_lu = np.linalg.solve(J, F)
    backward_lu = np.linalg.norm(J @ x_lu - F) / (np.linalg.norm(J) * np.linalg.norm(x_lu))
    assert backward < 10 * backward_lu + 1e-16
    # condensing: u_{k+1} = A_k u_k + ... from the exact u_1 amplifies its rounding
    # error by exp(12) a node
    us = x[p + 6 :].reshape(M - 2, n)
    u = us[0]
    for k in range(1, M - 2):
        u = np.asarray(bs.A[k - 1]) @ u + np.asarray(bs.T[k]) @ x[:p] - F[k * n : (k + 1) * n]
    assert not np.allclose(u, us[-1], rtol=1e-3)


@pytest.mark.parametrize("name", sorted(SCENES))
def test_block_shapes_are_those_of_the_linearisation(name):
    # the kernels take the factors' structure from `block_shapes`, not from a trace
    prob, z, sv, mesh = _problem(SCENES[name], 6, steps=4)
    for extra in (0, 1):
        dirs = None if extra == 0 else jnp.eye(len(sv))[:1]
        traced = jax.eval_shape(
            lambda z, sv, m, d=dirs: prob.linearise_blocks(z, sv, m, d)[1], z, sv, mesh
        )
        got = prob.block_shapes(extra)
        assert jax.tree.structure(traced) == jax.tree.structure(got)
        for a, b in zip(jax.tree.leaves(traced), jax.tree.leaves(got), strict=True):
            assert (a.shape, a.dtype) == (b.shape, b.dtype)
