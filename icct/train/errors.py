"""The error training, export and rollout raise on bad input (reported as a usage error)."""


class TrainError(Exception):
    """A bad environment id, run directory, configuration or policy/environment mismatch."""
