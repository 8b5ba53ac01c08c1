"""Reading the user's input files: regular files only, and never more than a bound.

A FIFO named as a campaign or a level file blocked the run at ``open`` for as long as
nothing wrote to it, and a device such as ``/dev/zero`` never ends: only a regular file
(after symbolic links) is opened, and at most ``limit + 1`` bytes are read, so the caller
can refuse a larger file by its size.
"""

from __future__ import annotations

import errno
import os
import stat
from pathlib import Path


def read_regular(path: str | Path, limit: int) -> bytes:
    """The first ``limit + 1`` bytes of the regular file at ``path``.

    Raises
    ------
    OSError
        When it cannot be read, or is not a regular file (a folder, FIFO, socket or
        device; ``strerror`` says which kind).
    """
    mode = os.stat(path).st_mode  # before open: opening a FIFO blocks
    if not stat.S_ISREG(mode):
        kind = ("a folder" if stat.S_ISDIR(mode) else "a FIFO" if stat.S_ISFIFO(mode)
                else "a socket" if stat.S_ISSOCK(mode) else "a device")
        raise OSError(errno.EINVAL, f"{kind}, not a regular file", str(path))
    with open(path, "rb") as f:
        return f.read(limit + 1)
