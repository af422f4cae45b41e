"""The one error type of the export package."""

from __future__ import annotations

from icct.errors import IcctError


class ExportError(IcctError, ValueError):
    """A policy or an option that cannot be rendered or compiled as asked; the message says
    what to change."""
