"""The schema an environment carries: its observation and action vectors as IR inputs/outputs."""

from __future__ import annotations

from dataclasses import dataclass

from icct.ir import Input, Output


@dataclass(frozen=True)
class Schema:
    """Names, units and ranges of an environment's observation and action vectors.

    ``inputs`` has one entry per observation entry, in order. A Box action space has
    ``outputs`` (one per action entry); a Discrete one has ``actions`` (one name per index).
    """

    inputs: tuple[Input, ...]
    outputs: tuple[Output, ...] = ()
    actions: tuple[str, ...] | None = None
