"""Reading input files with a size limit: a path to a device such as ``/dev/zero`` (or a
runaway file) ends in a clear error instead of filling the memory."""

from __future__ import annotations

import errno
import os

MAX_BYTES = 256 << 20  # far beyond any policy or property file (a 1M-node tree is ~100 MB)


def read_bytes(path: str | os.PathLike[str]) -> bytes:
    """The bytes of ``path``; OSError (EFBIG, "more than 256 MiB") past ``MAX_BYTES``."""
    with open(path, "rb") as fh:
        data = fh.read(MAX_BYTES + 1)
    if len(data) > MAX_BYTES:
        raise OSError(errno.EFBIG, f"more than {MAX_BYTES >> 20} MiB (not an input file?)",
                      os.fspath(path))
    return data
