"""The one error type of the IR: every bad file, argument or tree raises it."""

from __future__ import annotations

from ..errors import IcctError


class IRError(IcctError, ValueError):
    """An invalid policy, file or argument.

    ``path`` is the JSON path of the offending value (``$.nodes[3].split.threshold``),
    or ``None`` when the problem is not tied to one place in a file; ``source`` names the
    file it came from, when there is one.
    """

    def __init__(self, message: str, path: str | None = None, source: str | None = None) -> None:
        self.path = path
        self.reason = message
        self.source = source
        where = ": ".join(p for p in (source, path) if p)
        super().__init__(f"{where}: {message}" if where else message)
