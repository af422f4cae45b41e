"""The error verify raises for a bad property file or expression."""


class PropertyError(ValueError):
    """A property file or expression that cannot be read; the message names where."""
