"""Run chunks of lanes: in this process one after the other (`client=None`), or as tasks
on a Dask cluster, gathered as they finish, each stored as it arrives (`ChunkStore`).

A chunk's task returns its result (with where its time went on the worker, the
`_ledger` kinds; the client adds them to its own ledger as `worker_` kinds) or, when
the chunk's computation raised, the error as text: such a chunk is marked failed (its
lanes come back as failed lanes) and is not retried in this run, since the same inputs
fail the same way. A chunk whose worker was lost is rerun by Dask on another worker;
when that keeps happening (Dask's KilledWorker) it is submitted again at most
`retries` times, then marked failed.
Failed chunks are not stored, so a later resume tries them again.
"""

from __future__ import annotations

import sys
import time
import traceback
import uuid
from dataclasses import dataclass

from tqdm.auto import tqdm

from .. import _ledger


@dataclass
class Chunk:
    """One task: `fn(*args)` computes the lanes `lanes` (indices into the whole run);
    `key` is the digest of what it computes (the store's file name)."""

    lanes: list
    key: str
    fn: object
    args: tuple
    result: dict | None = None
    attempts: int = 0

    @property
    def first(self) -> int:
        return int(self.lanes[0])


def guarded(fn, *args) -> dict:
    """`fn(*args)` as a chunk's task: its result dict with the wall time and the seconds
    by ledger kind it took (`ledger`), or the error (numerical or not) as text, so that
    a failing chunk is reported, not retried."""
    t0 = time.perf_counter()
    before = _ledger.snapshot()
    try:
        out = fn(*args)
    except Exception as e:  # noqa: BLE001 (reported as the chunk's failed lanes)
        tb = traceback.format_exc(limit=3)
        return dict(error=f"{type(e).__name__}: {e}", traceback=tb, wall_s=time.perf_counter() - t0)
    ledger = _ledger.since(before, digits=None)
    return dict(out, error=None, wall_s=time.perf_counter() - t0, ledger=ledger)


def run_chunks(
    chunks: list[Chunk], store, client=None, progress: bool = True, desc="lanes", retries: int = 2
) -> list[Chunk]:
    """Compute every chunk not in `store` (each `Chunk.result` set), storing each one as it
    finishes; returns `chunks` with their results, in their order."""
    todo = []
    for c in chunks:
        c.result = store.load(c.first, c.key)
        if c.result is None:
            todo.append(c)
    n_lanes = sum(len(c.lanes) for c in chunks)
    bar = (
        tqdm(
            total=n_lanes, desc=desc, unit="lane", file=sys.stderr, leave=False, dynamic_ncols=True
        )
        if progress
        else None
    )
    if bar is not None:
        bar.update(n_lanes - sum(len(c.lanes) for c in todo))

    def finish(c: Chunk, result: dict) -> None:
        c.result = result
        # a failed chunk is not stored: a later run tries it once more (its cause may be
        # gone, e.g. a worker's memory), and within a run it is not retried
        if result.get("error") is None:
            store.save(c.first, c.key, result)
        if bar is not None:
            bar.update(len(c.lanes))

    if client is None:
        for c in todo:
            c.attempts += 1
            finish(c, guarded(c.fn, *c.args))
    else:
        _on_cluster(client, todo, finish, retries)
    if bar is not None:
        bar.close()
    return chunks


def _on_cluster(client, todo: list[Chunk], finish, retries: int) -> None:
    from distributed import as_completed

    # the chunk a future computes; `pure=False`: a resubmission is a new task
    owner = {}

    def submit(c: Chunk):
        c.attempts += 1
        # a fresh key a submission: keys are shared by every client of a scheduler
        fut = client.submit(guarded, c.fn, *c.args, pure=False, key=f"epishell-{uuid.uuid4().hex}")
        owner[fut.key] = c
        return fut

    pending = as_completed([submit(c) for c in todo])
    for fut in pending:
        c = owner.pop(fut.key)
        try:
            result = fut.result()
            # the worker's seconds by kind, kept apart from this process's own (in
            # parallel on several workers, they add up to more than the wall time)
            for kind, seconds in result.get("ledger", {}).items():
                _ledger.charge(_ledger.WORKER + kind, seconds)
        except Exception as e:  # noqa: BLE001 (a lost worker, Dask's KilledWorker, ...)
            if c.attempts <= retries:
                pending.add(submit(c))
                continue
            result = dict(error=f"{type(e).__name__}: {e}", lost=True, wall_s=0.0)
        finish(c, result)


def raise_failed(chunks: list[Chunk], what: str) -> None:
    """A RuntimeError naming the first chunk that failed (for the stacked batches, whose
    failed lanes are result codes: a chunk that raised is no lane's failure)."""
    for c in chunks:
        if c.result.get("error") is not None:
            raise RuntimeError(f"{what}: the chunk of lanes {c.lanes} raised {c.result['error']}")
