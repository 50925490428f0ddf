"""Serialised kernels: a fresh process runs a kernel without tracing it again.

JAX's persistent compilation cache skips XLA's compilation, but every new process still
traces the Python function and lowers it to StableHLO before the cache is even looked
up: for the steady kernels that is 1.5-2 s of the ~2.3-3.4 s a first solve took from the
cache. `load` exports a kernel once (`jax.export`), writes the serialised module next to
the compilation cache (atomically), and later processes deserialise it (milliseconds)
and call it; the compilation of the deserialised module is then a persistent-cache hit.

A stored module is found by a key made of the kernel's tag, the shapes and dtypes of its
arguments, and a fingerprint of this package's source files, the versions of JAX, jaxlib
and of the libraries traced into the kernels (equinox, optimistix, lineax: optimistix
0.1.0 added a result code, which renumbers ours, so its kernels' codes mean other things
to 0.0.11), the backend, the float64 flag and XLA_FLAGS: changing any of them makes a
new key, so a stale module is never called. Only concrete calls go through here; under
tracing (`jax.grad`, `vmap` of a solve) the kernels are called as plain jitted functions.
Set EPISHELL_JAX_EXPORT=0 to turn it off.

File names begin with the first 12 hex digits of the fingerprint. Loading a file
refreshes its modification time; whenever a new module is written, files of other
fingerprints (older package sources or JAX versions) unused for `MAX_AGE_DAYS` are
removed, so the folder does not grow with every upgrade. (Not at once: two environments
sharing a cache would otherwise delete each other's modules.)
"""

from __future__ import annotations

import functools
import hashlib
import importlib.metadata
import os
import pathlib
import time

import jax
import jaxlib
import numpy as np

from .. import _config
from .._atomic import atomic_write
from . import compile_lock
from .compile import kernel_jit, plain_jit
from .lapack_guard import runs_inline
from .map_limit import release_if_near_limit

_loaded: dict[str, object] = {}
MAX_AGE_DAYS = 7.0


def _library_versions() -> list[str]:

    out = []
    for name in ("equinox", "optimistix", "lineax"):
        try:
            out.append(f"{name}={importlib.metadata.version(name)}")
        except importlib.metadata.PackageNotFoundError:
            out.append(f"{name}=?")
    return out


@functools.lru_cache(maxsize=1)
def _fingerprint() -> str:
    h = hashlib.sha256()
    # every source file of the package (this module lives in a subpackage of it)
    pkg = pathlib.Path(__file__).resolve().parent.parent
    for path in sorted(pkg.rglob("*.py")):
        h.update(str(path.relative_to(pkg)).encode())
        h.update(path.read_bytes())
    for part in (
        jax.__version__,
        jaxlib.__version__,
        *_library_versions(),
        jax.default_backend(),
        str(jax.config.jax_enable_x64),
        _config.xla_flags(),
    ):
        h.update(part.encode())
    return h.hexdigest()


def _folder() -> str | None:
    if not _config.export_enabled():
        return None
    d = jax.config.jax_compilation_cache_dir
    return os.path.join(d, "exported") if d else None


def _key(tag: str, args) -> str:
    leaves, tree = jax.tree.flatten(args)
    spec = tuple((tuple(getattr(a, "shape", ())), getattr(a, "dtype", type(a))) for a in leaves)
    return _key_of(_fingerprint(), tag, tree, spec)


@functools.lru_cache(maxsize=1024)
def _key_of(fingerprint: str, tag: str, tree, spec) -> str:
    # cached: hashing the fingerprint and the spec's strings was ~0.1 ms of a warm solve
    spec = [
        (shape, str(dtype) if not isinstance(dtype, type) else dtype.__name__)
        for shape, dtype in spec
    ]
    h = hashlib.sha256(f"{fingerprint}|{tag}|{tree}|{spec}".encode())
    return h.hexdigest()[:32]


def _write(path: str, data: bytes) -> None:
    def write(tmp):
        with open(tmp, "wb") as f:
            f.write(data)

    atomic_write(path, write)


class Entry:
    """A loaded (or freshly exported) kernel: `call(*args)` runs it. Its first call in
    this process (where it is compiled, or read from the persistent cache) holds the
    kernel's `compile_lock` (`lock`, a path; None: no lock), so that processes
    starting the same kernel at once compile it once."""

    def __init__(self, ex, lock: str | None = None):
        self.ex = ex
        self._kernel = kernel_jit(ex.call)
        self._lock = lock
        self._zeros = {}

    def call(self, *args):
        if self._lock is None:
            return self._kernel(*args)
        with compile_lock.held(self._lock):
            out = self._kernel(*args)  # returns once compiled (and cached)
        self._lock = None
        return out

    @functools.cached_property
    def runs_inline(self) -> bool:
        """Whether every LAPACK call of the module stays inline, so that it can run on
        several CPU devices at once (`lapack_guard`; read from the stored module, so a
        fresh process does not trace the kernel to know)."""
        return runs_inline(self.ex.mlir_module())

    def zeros(self, i: int):
        """Zeros shaped like positional argument i of the export (numpy)."""
        z = self._zeros.get(i)
        if z is None:
            args, _ = jax.tree.unflatten(self.ex.in_tree, list(self.ex.in_avals))
            z = jax.tree.map(lambda a: np.zeros(a.shape, a.dtype), args[i])
            self._zeros[i] = z
        return z


def load(tag: str, key_args, build) -> Entry | None:
    """The stored kernel `tag` for arguments shaped like `key_args` (the arguments that,
    with `tag`, determine all others). `build()` -> (jitted fn, full example args) is
    called only when it has to be exported. None when exporting is off."""
    folder = _folder()
    if folder is None:
        return None
    key = _key(tag, key_args)
    got = _loaded.get(key)
    if got is not None:
        return got
    release_if_near_limit()  # a kernel new to this process: room for its mappings
    path = _path(folder, key)
    lock = path + ".lock"
    with compile_lock.held(lock):  # one process exports a new kernel, the others read it
        ex = _read_or_export(path, build, folder)
    got = Entry(ex, lock)
    _loaded[key] = got
    return got


def _read_or_export(path: str, build, folder: str):
    """The stored module at `path`, or the kernel of `build()` exported and stored."""
    ex = None
    if os.path.exists(path):
        try:
            with open(path, "rb") as f:
                ex = jax.export.deserialize(bytearray(f.read()))
        except Exception:  # a damaged or foreign file: export again
            ex = None
        else:
            try:
                os.utime(path)  # in use (see _prune)
            except OSError:
                pass
    if ex is None:
        fn, args = build()
        ex = jax.export.export(plain_jit(fn))(*args)
        try:
            _write(path, ex.serialize())
        except OSError:  # read-only cache: keep it in this process only
            pass
        else:
            _prune(folder)
    return ex


def stored(tag: str, key_args) -> bool:
    """Whether the kernel `tag` for arguments shaped like `key_args` (arrays or
    `jax.ShapeDtypeStruct`s) is loaded in this process or stored on disk."""
    folder = _folder()
    if folder is None:
        return False
    key = _key(tag, key_args)
    return key in _loaded or os.path.exists(_path(folder, key))


def _path(folder: str, key: str) -> str:
    """The file of the stored module `key` (named by the fingerprint, see above)."""
    return os.path.join(folder, f"{_fingerprint()[:12]}-{key}.jaxexport")


def _prune(folder: str) -> None:
    """Remove stored modules of other fingerprints unused for MAX_AGE_DAYS (and their
    lock files)."""

    mine = _fingerprint()[:12] + "-"
    limit = time.time() - MAX_AGE_DAYS * 86400.0
    try:
        names = os.listdir(folder)
    except OSError:
        return
    for name in names:
        if not name.endswith((".jaxexport", ".jaxexport.lock")) or name.startswith(mine):
            continue
        path = os.path.join(folder, name)
        try:
            if os.path.getmtime(path) < limit:
                os.remove(path)
        except OSError:  # removed meanwhile by another process, or read-only
            pass
