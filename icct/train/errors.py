"""The error training, export and rollout raise on bad input (reported as a usage error)."""

from ..errors import IcctError


class TrainError(IcctError):
    """A bad environment id, run directory, configuration or policy/environment mismatch."""
