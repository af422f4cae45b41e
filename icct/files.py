"""Input and output files: reads with a size limit (a path to a device such as
``/dev/zero`` ends in a clear error instead of filling the memory) and atomic writes (a
failed command leaves no half-written file)."""

from __future__ import annotations

import errno
import os
import stat

MAX_BYTES = 256 << 20  # far beyond any policy or property file (a 1M-node tree is ~100 MB)


def read_bytes(path: str | os.PathLike[str]) -> bytes:
    """The bytes of ``path``; OSError (EFBIG, "more than 256 MiB") past ``MAX_BYTES``."""
    with open(path, "rb") as fh:
        data = fh.read(MAX_BYTES + 1)
    if len(data) > MAX_BYTES:
        raise OSError(
            errno.EFBIG, f"more than {MAX_BYTES >> 20} MiB (not an input file?)", os.fspath(path)
        )
    return data


def write_text_atomic(path: str | os.PathLike[str], text: str) -> None:
    """Write ``text`` (UTF-8) to ``path`` so that the file is either complete or untouched."""
    write_atomic(path, text.encode("utf-8"))


def write_atomic(path: str | os.PathLike[str], data: bytes) -> None:
    """Write ``data`` to ``path`` so that the file is either complete or untouched.

    The data goes to a temporary file beside the target, which is then renamed over it.
    A symlink is written through (its target is replaced); an existing file keeps its
    permission bits, a new one gets the usual ones (0666 less the umask); anything but a
    regular file (a directory, a device, a FIFO) is refused. OSError names the path the
    caller gave.
    """
    import tempfile  # here: reading a file (icct info) need not import these
    from pathlib import Path

    shown = os.fspath(path)
    if not shown:
        raise OSError(errno.ENOENT, "empty output path", shown)
    target = Path(os.path.realpath(shown))
    try:
        info = target.stat()
        if stat.S_ISDIR(info.st_mode):
            raise OSError(errno.EISDIR, "is a directory", shown)
        if not stat.S_ISREG(info.st_mode):
            raise OSError(errno.EINVAL, "not a regular file (a rename would replace it)", shown)
        mode = stat.S_IMODE(info.st_mode)
    except FileNotFoundError:
        umask = os.umask(0)
        os.umask(umask)
        mode = 0o666 & ~umask
    except OSError as exc:
        raise OSError(exc.errno, exc.strerror, shown) from None
    try:
        fd, tmp = tempfile.mkstemp(prefix=f".{target.name}.", dir=target.parent)
    except OSError as exc:
        raise OSError(exc.errno, exc.strerror, shown) from None
    try:
        with os.fdopen(fd, "wb") as fh:
            fh.write(data)
        os.chmod(tmp, mode)
        os.replace(tmp, target)
    except BaseException as exc:
        Path(tmp).unlink(missing_ok=True)
        if isinstance(exc, OSError):
            raise OSError(exc.errno, exc.strerror, shown) from None
        raise
