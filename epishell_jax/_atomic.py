"""Atomic file writes: write to a temporary file in the target folder, then rename it
over the target (atomic on POSIX), so that a reader never sees a half-written file and an
interrupted write leaves the old one."""

from __future__ import annotations

import os
import tempfile
from collections.abc import Callable


def atomic_write(path: str, write: Callable[[str], None], suffix: str = ".tmp") -> None:
    """Call `write(tmp_path)` on a fresh temporary file next to `path`, then move it to
    `path`; the temporary file is removed if `write` fails."""
    folder = os.path.dirname(os.path.abspath(path))
    os.makedirs(folder, exist_ok=True)
    fd, tmp = tempfile.mkstemp(suffix=suffix, dir=folder)
    os.close(fd)
    try:
        write(tmp)
        os.replace(tmp, path)
    except BaseException:
        if os.path.exists(tmp):
            os.remove(tmp)
        raise
