"""The conventions every result shares: `to_xarray`, `to_netcdf`, `summary`, `final`,
and `es.load` reading any result file back: SteadyState and DesignResult here, a batch
with a failed lane in test_numerics.py, Branch and Diagram in test_diagram.py,
Trajectory in test_dynamics.py."""

import jax
import numpy as np
import pytest
import xarray as xr

import epishell_jax as es

SCENE = es.Scene(la=0.3, zeta_c=4.0, volume="fixed")


@pytest.fixture(scope="module")
def state():
    return es.solve_steady(SCENE)


def _same_leaves(a, b):
    assert jax.tree.structure(a) == jax.tree.structure(b)
    for x, y in zip(jax.tree.leaves(a), jax.tree.leaves(b), strict=True):
        x, y = np.asarray(x), np.asarray(y)
        assert x.dtype == y.dtype and np.array_equal(x, y, equal_nan=True)


def test_steady_state_round_trip_is_exact(state, tmp_path):
    state.to_netcdf(tmp_path / "s.nc")
    back = es.load(tmp_path / "s.nc")
    assert isinstance(back, es.SteadyState) and back.summary() == state.summary()
    _same_leaves(state, back)
    assert back.mesh == state.mesh and back.scene == state.scene and back.final is back
    # the file is also a plain dataset of profiles with the observables as attributes
    ds = xr.open_dataset(tmp_path / "s.nc", engine="h5netcdf")
    assert ds["x"].dims == ("s",) and float(ds.attrs["L"]) == float(state.L)
    ds.close()


def test_loaded_state_warm_starts_as_the_original(state, tmp_path):
    state.to_netcdf(tmp_path / "s.nc")
    back = es.load(tmp_path / "s.nc")
    nxt = SCENE.replace(zeta_c=4.3)
    a, b = es.solve_steady(nxt, guess=state), es.solve_steady(nxt, guess=back)
    assert int(a.newton_steps) == int(b.newton_steps)
    assert float(a.L) == float(b.L) and float(a.P) == float(b.P)


def test_absent_neck_is_nan_in_arrays_and_none_in_summary(state):
    assert np.isnan(float(state.neck_radius))
    assert state.summary()["neck_radius"] is None


def test_design_result_round_trip(state, tmp_path):
    # the container only (a design run is in test_design.py): every field comes back
    res = es.DesignResult(
        scene=SCENE,
        state=state,
        params=np.array([0.3, 4.0]),
        names=("la", "zeta_c"),
        history={
            "loss": np.array([1.0, 0.5]),
            "params": np.array([[0.2, 3.0], [0.3, 4.0]]),
            "grad_norm": np.array([2.0, 1.0]),
            "accepted": np.array([True, False]),
        },
        converged=False,
        message="max_steps",
    )
    res.to_netcdf(tmp_path / "d.nc")
    back = es.load(tmp_path / "d.nc")
    assert isinstance(back, es.DesignResult) and back.summary() == res.summary()
    assert back.names == res.names and back.scene == res.scene
    for k, v in res.history.items():
        assert back.history[k].dtype == v.dtype and np.array_equal(back.history[k], v)
    _same_leaves(back.final, state)


def test_load_rejects_missing_and_foreign_files(tmp_path):
    with pytest.raises(ValueError, match="path"):
        es.load(tmp_path / "missing.nc")
    xr.Dataset({"a": ("x", np.arange(3.0))}).to_netcdf(tmp_path / "f.nc", engine="h5netcdf")
    with pytest.raises(ValueError, match="no epishell_jax result"):
        es.load(tmp_path / "f.nc")


def test_one_stop_reason_vocabulary():
    """Branches, diagram lanes and trajectories draw their stop reasons from
    `es.STOP_REASONS` (the kernels' codes and the lane's type included)."""
    import typing

    from epishell_jax._continuation.lane import Stop
    from epishell_jax._dynamics.stepping import STOP_CODES
    from epishell_jax._results import BRANCH_STOPS, CHUNK_STOPS, TRAJECTORY_STOPS

    assert set(typing.get_args(Stop)) == set(BRANCH_STOPS)
    assert STOP_CODES[1:] == TRAJECTORY_STOPS and STOP_CODES[0] == "running"
    assert set(BRANCH_STOPS) | set(TRAJECTORY_STOPS) | set(CHUNK_STOPS) == set(es.STOP_REASONS)
    assert all(isinstance(v, str) and v for v in es.STOP_REASONS.values())
