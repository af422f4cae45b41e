"""The error verify raises for a bad property file or expression."""

from icct.errors import IcctError


class PropertyError(IcctError, ValueError):
    """A property file or expression that cannot be read; the message names where."""
