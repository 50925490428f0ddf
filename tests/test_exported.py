"""Serialised kernels (`_exported`): stored once, called again without tracing, never
stale, and a damaged file is replaced."""

import os

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import epishell_jax as es
from epishell_jax._solver import exported as _exported


@pytest.fixture
def folder(tmp_path, monkeypatch):
    monkeypatch.setattr(_exported, "_folder", lambda: str(tmp_path))
    monkeypatch.setattr(_exported, "_loaded", {})
    return tmp_path


def _fn():
    return jax.jit(lambda x, d: {"y": jnp.sin(x) * d["a"], "n": [x.sum(), d["a"] * 2]})


def test_stored_then_loaded_without_building(folder):
    x, d = jnp.linspace(0.0, 1.0, 5), {"a": jnp.asarray(3.0)}
    built = []

    def build():
        built.append(1)
        return _fn(), (x, d)

    e1 = _exported.load("toy", (x,), build)
    files = [f for f in os.listdir(folder) if not f.endswith(".lock")]
    assert built == [1] and len(files) == 1 and files[0].endswith(".jaxexport")
    _exported._loaded.clear()
    e2 = _exported.load("toy", (x,), build)  # from the file: nothing traced or built
    assert built == [1] and e2 is not e1
    out, ref = e2.call(x, d), _fn()(x, d)
    np.testing.assert_array_equal(out["y"], ref["y"])
    np.testing.assert_array_equal(out["n"][1], ref["n"][1])
    # the stored module knows its argument shapes (zeros for a missing factor)
    z = e2.zeros(1)
    assert z["a"].shape == () and float(z["a"]) == 0.0


def test_stored_says_whether_a_kernel_is_on_disk_for_these_shapes(folder):
    """`stored` (the diagram's narrowing asks it) finds a stored kernel from shapes
    alone, in this process or on disk, and not for other shapes or tags."""
    x, d = jnp.linspace(0.0, 1.0, 5), {"a": jnp.asarray(3.0)}
    like = lambda n: (jax.ShapeDtypeStruct((n,), x.dtype),)
    assert not _exported.stored("toy", like(5))
    _exported.load("toy", (x,), lambda: (_fn(), (x, d)))
    assert _exported.stored("toy", like(5))
    _exported._loaded.clear()
    assert _exported.stored("toy", like(5))  # on disk
    assert not _exported.stored("toy", like(6)) and not _exported.stored("other", like(5))


def test_key_changes_with_tag_shape_and_source(folder, monkeypatch):
    x = jnp.zeros(5)
    k = _exported._key("toy", (x,))
    assert _exported._key("toy2", (x,)) != k
    assert _exported._key("toy", (jnp.zeros(6),)) != k
    assert _exported._key("toy", (jnp.zeros(5, jnp.int32),)) != k
    # another version of the package's source gives another key (never a stale module)
    monkeypatch.setattr(_exported, "_fingerprint", lambda: "another source")
    assert _exported._key("toy", (x,)) != k


def test_fingerprint_changes_with_the_traced_libraries(monkeypatch):
    """Another optimistix (or equinox, lineax) gives another fingerprint: 0.1.0 added a
    result code, so a kernel stored under it returns codes that 0.0.11 reads as others."""
    import importlib.metadata as md

    _exported._fingerprint.cache_clear()
    fp = _exported._fingerprint()
    real = md.version
    monkeypatch.setattr(md, "version", lambda n: "0.0.11" if n == "optimistix" else real(n))
    _exported._fingerprint.cache_clear()
    try:
        assert _exported._fingerprint() != fp
    finally:
        monkeypatch.undo()
        _exported._fingerprint.cache_clear()
    assert _exported._fingerprint() == fp


def test_damaged_file_is_exported_again(folder):
    x, d = jnp.linspace(0.0, 1.0, 5), {"a": jnp.asarray(3.0)}
    _exported.load("toy", (x,), lambda: (_fn(), (x, d)))
    (path,) = [folder / f for f in os.listdir(folder) if f.endswith(".jaxexport")]
    path.write_bytes(b"not a module")
    _exported._loaded.clear()
    built = []
    e = _exported.load("toy", (x,), lambda: (built.append(1), (_fn(), (x, d)))[1])
    assert built == [1]
    np.testing.assert_allclose(e.call(x, d)["y"], 3.0 * np.sin(np.asarray(x)), rtol=1e-15)
    assert path.read_bytes() != b"not a module"


def test_solve_goes_through_the_stored_kernel_and_matches_jit(folder, monkeypatch):
    sc = es.Scene(la=0.3, zeta=5.0, volume="free")
    a = es.solve_steady(sc)
    assert any(f.endswith(".jaxexport") for f in os.listdir(folder))
    monkeypatch.setenv("EPISHELL_JAX_EXPORT", "0")
    monkeypatch.setattr(_exported, "_folder", lambda: None)
    b = es.solve_steady(sc)
    assert float(a.L) == float(b.L) and float(a.error_estimate) == float(b.error_estimate)


def test_stale_modules_of_other_fingerprints_are_pruned(folder):
    """Writing a module removes other fingerprints' files unused for MAX_AGE_DAYS, and
    keeps recent ones (another environment may share the cache) and this fingerprint's."""
    import time

    mine = _exported._fingerprint()[:12]
    old = time.time() - (_exported.MAX_AGE_DAYS + 1) * 86400.0
    names = {
        "other_old": "0123456789ab-aa.jaxexport",
        "other_new": "0123456789ab-bb.jaxexport",
        "other_lock_old": "0123456789ab-aa.jaxexport.lock",
        "legacy_old": "cc.jaxexport",
        "mine_old": f"{mine}-dd.jaxexport",
        "unrelated_old": "notes.txt",
    }
    for k, n in names.items():
        (folder / n).write_bytes(b"x")
        if k.endswith("_old"):
            os.utime(folder / n, (old, old))
    x, d = jnp.linspace(0.0, 1.0, 5), {"a": jnp.asarray(3.0)}
    _exported.load("toy", (x,), lambda: (_fn(), (x, d)))
    left = set(os.listdir(folder))
    assert names["other_old"] not in left and names["legacy_old"] not in left
    assert names["other_lock_old"] not in left
    assert {names["other_new"], names["mine_old"], names["unrelated_old"]} <= left
    assert any(n.startswith(mine) and n != names["mine_old"] for n in left)  # the new one


def test_first_call_waits_while_another_process_compiles(folder):
    """The first call of a kernel in a process waits while another holds the kernel's
    compile lock (it compiles and writes the persistent cache meanwhile), then runs;
    later calls take no lock. (flock excludes two open files of one process as it does
    two processes, so a thread stands in for the other process.)"""
    import threading

    from epishell_jax._solver import compile_lock

    x, d = jnp.linspace(0.0, 1.0, 5), {"a": jnp.asarray(3.0)}
    e = _exported.load("toy", (x,), lambda: (_fn(), (x, d)))
    done = threading.Event()
    with compile_lock.held(e._lock):
        t = threading.Thread(target=lambda: (e.call(x, d), done.set()))
        t.start()
        assert not done.wait(1.0)  # waits for the holder
    assert done.wait(60.0)
    t.join()
    assert e._lock is None
    np.testing.assert_allclose(e.call(x, d)["y"], 3.0 * np.sin(np.asarray(x)), rtol=1e-15)


def test_compile_lock_gives_up_after_its_wait(tmp_path, monkeypatch):
    """A holder that never lets go (a hung compilation elsewhere) delays the others by
    at most WAIT_S."""
    import threading
    import time

    from epishell_jax._solver import compile_lock

    monkeypatch.setattr(compile_lock, "WAIT_S", 0.3)
    path = str(tmp_path / "k.lock")
    entered = []

    def enter():
        with compile_lock.held(path):
            entered.append(1)

    with compile_lock.held(path):
        t0 = time.monotonic()
        t = threading.Thread(target=enter)
        t.start()
        t.join(10.0)
        waited = time.monotonic() - t0
    assert entered == [1] and 0.25 < waited < 5.0
