"""Chunked runs on a Dask cluster (`client=`): equal to the same chunks in this process,
a store that resumes without recomputing finished chunks, a chunk that raises marked as
failed lanes, a lost worker costing only its chunk, and bad input refused up front."""

import os
import signal

import numpy as np
import pytest
import xarray as xr
from distributed import Client, LocalCluster

import epishell_jax as es
from epishell_jax import _ledger
from epishell_jax._distributed import diagram as chunked_diagram
from epishell_jax._distributed.client import cluster, connect
from epishell_jax._distributed.store import ChunkStore

LA = [0.3, 0.35, 0.4, 0.45]
SCENE = es.Scene(volume="free")
KW = dict(max_steps=6, progress=False)


def _diagram(**kw):
    return es.phase_diagram(SCENE, "zeta_c", LA, 15.0, chunk_size=2, **KW, **kw)


def _same_lanes(a, b, lanes=None):
    for i in range(len(a.la)) if lanes is None else lanes:
        x, y = a.branches[i], b.branches[i]
        assert a.stop_reasons[i] == b.stop_reasons[i]
        assert len(x) == len(y) > 0
        assert [(e.kind, e.value) for e in x.events] == [(e.kind, e.value) for e in y.events]
        for f in ("control", "L", "P"):
            np.testing.assert_allclose(
                np.asarray(getattr(x, f)), np.asarray(getattr(y, f)), rtol=0, atol=1e-12
            )


@pytest.fixture(scope="module")
def threads():
    """A local cluster of two worker threads in this process (its tasks reuse this
    process's compiled kernels; the worker processes of a real cluster are the slow
    tests')."""
    with (
        LocalCluster(
            n_workers=2, threads_per_worker=1, processes=False, dashboard_address=None
        ) as cluster,
        Client(cluster) as client,
    ):
        yield client


@pytest.fixture(scope="module")
def local():
    return _diagram()


def test_a_diagram_on_a_cluster_equals_the_same_chunks_in_this_process(threads, local, tmp_path):
    store = tmp_path / "store"
    before = _ledger.snapshot()
    d = _diagram(client=threads, checkpoint=store)
    _same_lanes(d, local)
    assert [c["lanes"] for c in d.chunks] == [[0, 1], [2, 3]]
    assert all(c["attempts"] == 1 and c["error"] is None for c in d.chunks)
    assert len(os.listdir(store)) == 2  # one file a finished chunk
    # the workers' seconds came back with their chunks
    assert _ledger.since(before, digits=None).get("worker_corrector", 0.0) > 0
    before = _ledger.snapshot()
    again = _diagram(client=threads, checkpoint=store)
    assert [c["attempts"] for c in again.chunks] == [0, 0]  # nothing recomputed
    assert not any(k.startswith("worker_") for k in _ledger.since(before, digits=None))
    _same_lanes(again, local)
    # the chunks' record survives the NetCDF round trip
    d.to_netcdf(tmp_path / "d.nc")
    assert es.load(tmp_path / "d.nc").chunks == d.chunks


def test_an_interrupted_client_resumes_without_recomputing_finished_chunks(
    threads, local, tmp_path, monkeypatch
):
    store = tmp_path / "store"
    save = ChunkStore.save

    def dies_after_one(self, *a, **k):
        save(self, *a, **k)
        raise RuntimeError("the client process died")

    monkeypatch.setattr(ChunkStore, "save", dies_after_one)
    with pytest.raises(RuntimeError, match="died"):
        _diagram(client=threads, checkpoint=store)
    monkeypatch.setattr(ChunkStore, "save", save)
    assert len(os.listdir(store)) == 1
    d = _diagram(client=threads, checkpoint=store)
    assert sorted(c["attempts"] for c in d.chunks) == [0, 1]  # one stored, one computed
    _same_lanes(d, local)


def test_a_chunk_that_raises_is_marked_failed_and_the_others_are_unaffected(
    threads, local, monkeypatch, tmp_path
):
    real = chunked_diagram.diagram_chunk
    calls = tmp_path / "calls"  # a file: the task is a pickled copy of this function

    def breaks_at_04(scenes, opts, la, *rest):
        with open(calls, "a") as f:
            f.write(f"{la[0]}\n")
        if np.any(np.isclose(la, 0.4)):
            raise FloatingPointError("injected: the corrector returned NaN")
        return real(scenes, opts, la, *rest)

    monkeypatch.setattr(chunked_diagram, "diagram_chunk", breaks_at_04)
    store = tmp_path / "store"
    d = _diagram(client=threads, checkpoint=store)
    assert d.stop_reasons[2:] == ["chunk_failed", "chunk_failed"]
    assert list(d.failed) == [False, False, True, True]
    assert "injected" in d.chunks[1]["error"] and d.chunks[0]["error"] is None
    assert len(calls.read_text().split()) == 2  # the failing chunk ran once: not retried
    assert [c["attempts"] for c in d.chunks] == [1, 1]
    _same_lanes(d, local, lanes=[0, 1])
    assert d.line("fold").shape == (4,)
    # the failed chunk is not stored: a resume (its cause gone) computes it, only it
    assert len(os.listdir(store)) == 1
    monkeypatch.setattr(chunked_diagram, "diagram_chunk", real)
    again = _diagram(client=threads, checkpoint=store)
    assert [c["attempts"] for c in again.chunks] == [0, 1]
    _same_lanes(again, local)


def test_reproduce_refuses_an_in_process_cluster(threads, tmp_path):
    with pytest.raises(ValueError, match="in-process"):
        es.reproduce("bending-a", quick=True, out=tmp_path / "r", client=threads)
    assert not (tmp_path / "r").exists()


def test_bad_input_is_refused_before_anything_is_computed(tmp_path):
    store = tmp_path / "store"
    for bad, match in (("tcp://127.0.0.1:8786", "client must be"), (object(), "client must be")):
        with pytest.raises(ValueError, match=match):
            es.phase_diagram(SCENE, "zeta_c", LA, 15.0, client=bad, checkpoint=store)
    for bad in (0, -2, 1.5, True):
        with pytest.raises(ValueError, match="chunk_size"):
            es.phase_diagram(SCENE, "zeta_c", LA, 15.0, chunk_size=bad, checkpoint=store)
    with pytest.raises(ValueError, match="callback"):
        es.phase_diagram(SCENE, "zeta_c", LA, 15.0, chunk_size=2, callback=print)
    with pytest.raises(ValueError, match="stacked batch"):
        es.solve_steady(SCENE, chunk_size=2)
    with pytest.raises(ValueError, match="stacked batch"):
        es.evolve(es.Scene(profile="sigmoid"), t_end=0.1, chunk_size=2)
    for bad in (0, -1, 2.0):
        with pytest.raises(ValueError, match="workers"):
            connect(workers=bad)
    with pytest.raises(ValueError, match="scheduler"):
        connect(scheduler="tcp://127.0.0.1:9", timeout=2)
    with pytest.raises(ValueError, match="one of them"):
        connect(scheduler="tcp://127.0.0.1:9", workers=2)
    with (
        LocalCluster(n_workers=1, processes=False, dashboard_address=None) as cluster,
        Client(cluster) as client,
    ):
        pass
    with pytest.raises(ValueError, match="not connected"):
        es.phase_diagram(SCENE, "zeta_c", LA, 15.0, client=client, checkpoint=store)
    assert not store.exists()  # nothing written


# ---- worker processes (each compiles or loads its kernels: slow) --------------------------


@pytest.fixture(scope="module")
def processes():
    """The local cluster of `--workers 2`: two processes, each on its own core."""
    with cluster(workers=2) as client:
        yield client


def _cores(client) -> list:
    return sorted(tuple(c) for c in client.run(os.sched_getaffinity, 0).values())


def _one_core_each() -> list:
    """What `_cores` gives for two workers pinned to this machine's first two cores."""
    return [(c,) for c in sorted(os.sched_getaffinity(0))[:2]]


@pytest.mark.slow
def test_two_worker_processes_give_the_diagram_of_this_process(processes, tmp_path):
    if len(os.sched_getaffinity(0)) >= 2:
        assert _cores(processes) == _one_core_each()
    la = np.linspace(0.3, 0.65, 8)
    one = es.phase_diagram(SCENE, "zeta_c", la, 15.0, chunk_size=2, **KW)
    before = _ledger.snapshot()
    two = es.phase_diagram(SCENE, "zeta_c", la, 15.0, chunk_size=2, client=processes, **KW)
    _same_lanes(two, one)
    # where the workers' time went comes back with their chunks (at most their wall
    # time), and none of it is this process's own
    gained = _ledger.since(before, digits=None)
    worker = {k: v for k, v in gained.items() if k.startswith("worker_")}
    assert worker.get("worker_corrector", 0.0) > 0
    assert sum(worker.values()) <= sum(c["wall_s"] for c in two.chunks)
    assert gained.get("corrector", 0.0) == 0.0


@pytest.mark.slow
def test_a_worker_killed_mid_diagram_costs_only_its_chunk(processes, tmp_path, monkeypatch):
    la = np.linspace(0.3, 0.65, 8)
    one = es.phase_diagram(SCENE, "zeta_c", la, 15.0, chunk_size=2, **KW)
    save, killed = ChunkStore.save, []

    def kill_a_busy_worker(self, *a, **k):
        save(self, *a, **k)
        if not killed:
            busy = [w for w, keys in processes.processing().items() if keys]
            pids = processes.run(os.getpid, workers=busy[:1])
            for pid in pids.values():
                os.kill(pid, signal.SIGKILL)
            killed.append(busy[:1])

    monkeypatch.setattr(ChunkStore, "save", kill_a_busy_worker)
    two = es.phase_diagram(
        SCENE, "zeta_c", la, 15.0, chunk_size=2, client=processes, checkpoint=tmp_path / "s", **KW
    )
    assert killed and killed[0]  # a worker was running a chunk when it was killed
    _same_lanes(two, one)
    assert all(c["error"] is None for c in two.chunks)
    processes.wait_for_workers(2, timeout=60)
    if len(os.sched_getaffinity(0)) >= 2:  # the restarted worker is pinned again
        assert _cores(processes) == _one_core_each()


@pytest.mark.slow
def test_stacked_batches_in_chunks_equal_the_whole_batch(processes):
    las = np.linspace(0.2, 0.8, 6)
    st = es.stack_scenes(
        [es.Scene(la=float(v), zeta_c=1.0 + 3 * (v > 0.6), volume="fixed") for v in las]
    )
    whole = es.solve_steady(st)
    here = es.solve_steady(st, chunk_size=4)
    there = es.solve_steady(st, chunk_size=4, client=processes)
    assert here.mesh == whole.mesh and len(here) == 6
    for f in ("L", "P", "volume", "error_estimate"):
        np.testing.assert_array_equal(np.asarray(getattr(there, f)), np.asarray(getattr(here, f)))
    # the whole batch and the chunks converge apart only by Newton's tolerance (1e-9)
    np.testing.assert_allclose(np.asarray(here.L), np.asarray(whole.L), rtol=0, atol=1e-8)
    assert np.all(np.asarray(here.success))
    sig = es.stack_scenes([es.Scene(profile="sigmoid", la=v, zeta_c=2.0) for v in (0.3, 0.5, 0.7)])
    tw = es.evolve(sig, t_end=0.2, nodes=65)
    tc = es.evolve(sig, t_end=0.2, nodes=65, chunk_size=2, client=processes)
    assert tc.stop_reason == tw.stop_reason
    np.testing.assert_allclose(tc.t, tw.t, rtol=0, atol=1e-12)
    # the same steps; the states agree to rounding of differently compiled programs: a
    # worker has one CPU device, this process two (the same lanes on 1 and 2 devices in
    # two processes: 3.6e-11 apart with session 27's code, 9.5e-11 now)
    np.testing.assert_allclose(tc.fields["x"], tw.fields["x"], rtol=0, atol=1e-9)


def test_the_command_line_refuses_a_bad_cluster_before_computing(tmp_path):
    from typer.testing import CliRunner

    from epishell_jax.cli import app

    out = tmp_path / "d.nc"
    for args, match in (
        (["diagram", "--workers", "0"], "workers must be"),
        (["diagram", "--workers", "2", "--scheduler", "tcp://h:1"], "one of them"),
        (["diagram", "--chunk-size", "0"], "chunk_size"),
        (["reproduce", "rescalingtension-a", "--quick", "--workers", "-1"], "workers must be"),
    ):
        res = CliRunner().invoke(
            app,
            [*args, "--out", str(out)]
            if args[0] == "diagram"
            else [*args, "--out", str(tmp_path / "r")],
        )
        assert res.exit_code == 2 and match in res.output, res.output
    assert not out.exists() and not (tmp_path / "r").exists()


@pytest.mark.slow
def test_the_command_line_and_reproduce_on_worker_processes(processes, tmp_path):
    import json
    import subprocess
    import sys

    la = "0.3,0.35,0.4,0.45"
    cmd = [sys.executable, "-m", "epishell_jax.cli", "diagram", "--volume", "free"]
    cmd += ["--la-values", la, "--max-steps", "6", "--chunk-size", "2", "--workers", "2"]
    cmd += ["--json", "--out", str(tmp_path / "d.nc")]
    res = subprocess.run(cmd, capture_output=True, text=True, timeout=600)
    assert res.returncode == 0, res.stderr[-2000:]
    got = es.load(tmp_path / "d.nc")
    _same_lanes(got, _diagram())
    assert json.loads(res.stdout)["stop_reason"] == got.stop_reasons
    runs = es.reproduce("rescalingtension-a", quick=True, out=tmp_path / "r", client=processes)
    assert [(r.name, r.status) for r in runs] == [("rescalingtension-a", "done")]
    assert (tmp_path / "r" / "rescalingtension-a.png").exists()
    # a shape diagram panel: its task's child process sends the lanes out in chunks
    (run,) = es.reproduce("bending-a", quick=True, out=tmp_path / "r", client=processes)
    assert run.status == "done", run.status
    d = es.load(run.netcdf)
    assert len(d.la) == 3 and not any(d.failed) and "chunk_failed" not in d.stop_reasons
    stores = list((tmp_path / "r" / "work").rglob("*.chunks"))
    assert stores and any(f.name.startswith("chunk-") for f in stores[0].iterdir())
    # a diagram of both signs: its four diagrams (la < 1, la = 1, each sign) share the
    # workers at once; each comes back whole, as in this process
    (run,) = es.reproduce("nematicbending-a", quick=True, out=tmp_path / "r", client=processes)
    assert run.status == "done", run.status
    assert run.profile.get("worker_corrector", 0) > 0
    parts = xr.open_datatree(run.netcdf)
    for name, n_lanes in (("pos", 2), ("neg", 2), ("pos1", 1), ("neg1", 1)):
        stops = list(parts[name].dataset["stop_reason"].values)
        assert len(stops) == n_lanes and "chunk_failed" not in stops, (name, stops)
