"""Whether a compiled program can run on several CPU devices at once without the jaxlib
LAPACK deadlock: every LAPACK call in it must run inline on its caller's thread.

Why: jaxlib 0.10's CPU LAPACK kernels (lapack_kernels.cc, `GetLapackBatchChunkSize` and
`ParallelBatchMap`) split a batch of matrices whose FLOP estimate reaches 200000 into
chunks, schedule them on the intra-op thread pool and wait for them. Two devices that do
this at the same time can each hold a pool thread while waiting for chunks that only
those threads could run: the process then hangs at 0 % CPU (measured here: 512 9 x 9 LU
factorisations per call on each of two devices hang; 128 do not). Below the threshold
the kernel runs the whole batch inline and takes no pool thread, so a program whose
every LAPACK call stays below it cannot hang this way.

The cost estimates are jaxlib's own (per matrix, real float64); calls of kernels not
listed here count as safe only when they are not batched.
"""

from __future__ import annotations

import math
import re

#: jaxlib's kMinWorkPerTask: a batch with less estimated work than this runs inline
MIN_WORK_PER_TASK = 200_000

_CALL = re.compile(r"custom_call @(lapack_\w+)\(.*?\).*?: \((.*?)\) ->")
_TENSOR = re.compile(r"tensor<([0-9x]*)x?[a-z]+[0-9]*>")


def _dims(spec: str) -> list[int]:
    return [int(d) for d in spec.split("x") if d]


def _kernel(target: str) -> str:
    # lapack_dgetrf_ffi -> getrf (precision letter and suffix dropped)
    name = target.removeprefix("lapack_").removesuffix("_ffi")
    return name[1:]


def call_work(target: str, operands: list[list[int]]) -> tuple[int, int]:
    """(batch, estimated FLOP per matrix) of one LAPACK call as jaxlib estimates them
    (per matrix 0 when the kernel's estimate is not known here)."""
    k = _kernel(target)
    if k == "gtsv":  # (dl, d, du, b): batch over the leading axes of the diagonals
        return math.prod(operands[0][:-1]), 0
    if k == "trsm":  # (a, b): the right-hand sides b carry the batch
        if len(operands) < 2 or len(operands[1]) < 2:
            return 1, 0
        *batch, r, c = operands[1]
        return math.prod(batch), r * c * max(r, c)
    if len(operands[0]) < 2:
        return 1, 0
    *batch, r, c = operands[0]
    m = min(r, c)
    if k == "getrf":
        cost = r * c * m
    elif k in ("geqrf", "geqp3"):
        cost = 2 * r * c * m - (2 * m**3) // 3
    elif k == "orgqr":
        t = operands[1][-1]
        cost = 4 * r * c * t - 2 * t * t * (r + c) + (4 * t**3) // 3
    elif k == "potrf":
        cost = r**3 // 3
    else:
        cost = 0
    return math.prod(batch), cost


def runs_inline(hlo_text: str) -> bool:
    """Whether every LAPACK call of a lowered program (`jax.jit(f).lower(...).as_text()`)
    runs inline: unbatched, or batched with less than MIN_WORK_PER_TASK estimated work."""
    for target, types in _CALL.findall(hlo_text):
        operands = [_dims(t) for t in _TENSOR.findall(types)]
        batch, cost = call_work(target, operands)
        if batch > 1 and (cost == 0 or batch * cost >= MIN_WORK_PER_TASK):
            return False
    return True
