"""Checkpoints of a continuation (a mixin of `Driver`): the lanes' numpy state pickled
atomically, and restored only into the same computation (same scenes and options)."""

from __future__ import annotations

import pickle

import numpy as np

from .._atomic import atomic_write

#: the checkpoint format; a file of another version is refused
VERSION = 3


class Checkpointing:
    """Methods of `Driver` that save and restore its state."""

    def save(self, path) -> None:
        snap = self.snapshot()

        def write(tmp):
            with open(tmp, "wb") as f:
                pickle.dump(snap, f)

        atomic_write(path, write)

    def snapshot(self) -> dict:
        return dict(
            opts=self.opts,
            sv=self.sv,
            lanes=self.lanes,
            iterations=self.iterations,
            segments=self.segments,
            grow_to=self.grow_to,
            version=VERSION,
        )

    def restore(self, snap: dict) -> None:
        if (
            snap.get("version") != VERSION
            or snap["opts"] != self.opts
            or not np.array_equal(snap["sv"], self.sv)
        ):
            raise ValueError(
                "checkpoint belongs to another computation (different scenes "
                "or options); delete it or pass resume=False"
            )
        self.lanes = snap["lanes"]
        self.iterations = snap["iterations"]
        self.segments, self.grow_to = snap["segments"], snap["grow_to"]
        self._resize()
