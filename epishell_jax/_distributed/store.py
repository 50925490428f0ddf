"""The checkpoint store of a chunked run: one file per finished chunk, written atomically
as it arrives, named by a digest of what the chunk computes, so that a restarted run
loads the chunks it finished and never mixes in another computation's."""

from __future__ import annotations

import hashlib
import os
import pickle

from .._atomic import atomic_write

#: the format of a chunk file; a file of another version is not loaded
VERSION = 1


def digest(*parts) -> str:
    """A short hex digest of picklable parts (scenes' values, options, lane indices)."""
    return hashlib.sha256(pickle.dumps((VERSION, *parts), protocol=4)).hexdigest()[:16]


class ChunkStore:
    """The folder `path` holding `chunk-<first lane>-<digest>.pkl` files (None: no store);
    `resume=False` loads none of them (each finished chunk is written again)."""

    def __init__(self, path, resume: bool = True):
        self.path = None if path is None else os.fspath(path)
        self.resume = resume
        if self.path is not None:
            if os.path.exists(self.path) and not os.path.isdir(self.path):
                raise ValueError(
                    f"checkpoint: with client= or chunk_size= it is a folder of chunk files, "
                    f"and {self.path!r} is a file"
                )

    def _file(self, first: int, key: str) -> str:
        return os.path.join(self.path, f"chunk-{first:05d}-{key}.pkl")

    def load(self, first: int, key: str):
        """The stored result of the chunk, or None."""
        if self.path is None or not self.resume:
            return None
        f = self._file(first, key)
        if not os.path.exists(f):
            return None
        try:
            with open(f, "rb") as fh:
                got = pickle.load(fh)
        except Exception:  # noqa: BLE001 (unreadable, foreign or stale: computed again)
            return None
        return got if isinstance(got, dict) and got.get("version") == VERSION else None

    def save(self, first: int, key: str, result: dict) -> None:
        if self.path is None:
            return
        os.makedirs(self.path, exist_ok=True)

        def write(tmp):
            with open(tmp, "wb") as fh:
                pickle.dump(dict(result, version=VERSION), fh, protocol=4)

        atomic_write(self._file(first, key), write)
