"""The typed tree IR, version 1: immutable objects mirroring the JSON form.

A ``Policy`` maps an input vector (float64, length ``len(inputs)``) to a continuous output
vector or, when ``actions`` is set, to a discrete action. ``nodes[0]`` is the root; a
``Split`` sends an input to ``true`` when ``x[feature] op threshold`` holds (NaN: false).
Constructing a ``Policy`` validates it (see ``icct.ir.validate``), so every ``Policy``
object that exists is a valid tree.
"""

from __future__ import annotations

import numbers
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from types import MappingProxyType
from typing import Any, Literal, TypeVar, cast

from .errors import IRError

T = TypeVar("T")

FORMAT = "icct.tree"
VERSION = 1

Op = Literal["<=", "<"]
Role = Literal["state", "embedding"]
TransformKind = Literal["identity", "clip", "tanh_affine"]

OPS: tuple[str, ...] = ("<=", "<")
ROLES: tuple[str, ...] = ("state", "embedding")
TRANSFORM_KINDS: tuple[str, ...] = ("identity", "clip", "tanh_affine")


def _real(value: Any) -> Any:
    """Any real number (numpy scalars included) as a Python float; other values untouched
    so that validation can name them."""
    if isinstance(value, numbers.Real) and not isinstance(value, bool):
        try:
            return float(value)
        except OverflowError:
            return value  # an integer beyond float64: validation reports it
    return value


def _integer(value: Any) -> Any:
    """Any integer (numpy integers included) as a Python int; other values untouched."""
    if isinstance(value, numbers.Integral) and not isinstance(value, bool):
        return int(value)
    return value


def _set(obj: object, **values: Any) -> None:
    for key, value in values.items():
        object.__setattr__(obj, key, value)


@dataclass(frozen=True)
class Input:
    """One input feature and its declared operating domain (closed; ``None`` = unbounded)."""

    name: str
    unit: str = ""
    low: float | None = None
    high: float | None = None
    role: Role = "state"
    description: str | None = None

    def __post_init__(self) -> None:
        _set(
            self,
            low=None if self.low is None else _real(self.low),
            high=None if self.high is None else _real(self.high),
        )


@dataclass(frozen=True)
class Transform:
    """What the deployed controller applies to a leaf value u.

    identity: y = u;  clip: y = min(max(u, low), high);
    tanh_affine: y = low + 0.5·(tanh(u) + 1)·(high − low), evaluated in that order.
    """

    kind: TransformKind = "identity"
    low: float | None = None
    high: float | None = None

    def __post_init__(self) -> None:
        _set(
            self,
            low=None if self.low is None else _real(self.low),
            high=None if self.high is None else _real(self.high),
        )

    def ends(self) -> tuple[float, float]:
        """``(low, high)`` as floats, for a clip or tanh_affine transform (which validation
        gives both ends); a ValueError for one without them (identity)."""
        if self.low is None or self.high is None:
            raise ValueError(f"a {self.kind} transform has no low/high")
        return float(self.low), float(self.high)


IDENTITY = Transform()


@dataclass(frozen=True)
class Output:
    """One continuous output and the transform that is really deployed."""

    name: str
    unit: str = ""
    transform: Transform = IDENTITY
    description: str | None = None


@dataclass(frozen=True)
class Split:
    """Go to ``true`` iff ``x[feature] op threshold`` (float64; NaN compares false)."""

    feature: int
    op: Op
    threshold: float
    true: int
    false: int

    def __post_init__(self) -> None:
        _set(
            self,
            feature=_integer(self.feature),
            threshold=_real(self.threshold),
            true=_integer(self.true),
            false=_integer(self.false),
        )


@dataclass(frozen=True)
class ConstantLeaf:
    """One constant value per output."""

    values: tuple[float, ...]

    def __post_init__(self) -> None:
        _set(self, values=tuple(_real(v) for v in self.values))


@dataclass(frozen=True)
class Term:
    """``coef · x[feature]`` inside a linear leaf."""

    feature: int
    coef: float

    def __post_init__(self) -> None:
        _set(self, feature=_integer(self.feature), coef=_real(self.coef))


@dataclass(frozen=True)
class LinearOutput:
    """u = bias + Σ coef·x[feature], summed left to right in the order of ``terms``."""

    bias: float
    terms: tuple[Term, ...] = ()

    def __post_init__(self) -> None:
        _set(self, bias=_real(self.bias), terms=tuple(self.terms))


@dataclass(frozen=True)
class LinearLeaf:
    """One sparse affine controller per output."""

    outputs: tuple[LinearOutput, ...]

    def __post_init__(self) -> None:
        _set(self, outputs=tuple(self.outputs))


@dataclass(frozen=True)
class CategoricalLeaf:
    """A distribution over the policy's actions; the deployed action is the argmax
    (lowest index on ties)."""

    probs: tuple[float, ...]

    def __post_init__(self) -> None:
        _set(self, probs=tuple(_real(p) for p in self.probs))


Leaf = ConstantLeaf | LinearLeaf | CategoricalLeaf
Node = Split | ConstantLeaf | LinearLeaf | CategoricalLeaf


MAX_METADATA_DEPTH = 64


def freeze(value: Any, depth: int = 0) -> Any:
    """Deep read-only copy of a JSON value (dicts become mapping proxies, lists tuples)."""
    if depth > MAX_METADATA_DEPTH:
        raise IRError(f"metadata is nested deeper than {MAX_METADATA_DEPTH} levels", "$.metadata")
    if isinstance(value, Mapping):
        return MappingProxyType({k: freeze(v, depth + 1) for k, v in value.items()})
    if isinstance(value, list | tuple):
        return tuple(freeze(v, depth + 1) for v in value)
    return value


def thaw(value: Any) -> Any:
    """Plain JSON value (dicts and lists) from a frozen one."""
    if isinstance(value, Mapping):
        return {k: thaw(v) for k, v in value.items()}
    if isinstance(value, tuple):
        return [thaw(v) for v in value]
    return value


@dataclass(frozen=True)
class Policy:
    """A validated tree policy. Continuous when ``actions`` is None, else discrete."""

    name: str
    inputs: tuple[Input, ...]
    outputs: tuple[Output, ...]
    nodes: tuple[Node, ...]
    actions: tuple[str, ...] | None = None
    description: str | None = None
    metadata: Mapping[str, Any] = field(default_factory=dict, hash=False)
    _cache: dict[str, Any] = field(
        default_factory=dict, init=False, repr=False, compare=False, hash=False
    )

    def __post_init__(self) -> None:
        _set(
            self,
            inputs=tuple(self.inputs),
            outputs=tuple(self.outputs),
            nodes=tuple(self.nodes),
            metadata=freeze(self.metadata),
        )
        if self.actions is not None:
            _set(self, actions=tuple(self.actions))
        from .validate import check_policy

        check_policy(self)

    @property
    def is_discrete(self) -> bool:
        return self.actions is not None

    @property
    def input_names(self) -> tuple[str, ...]:
        return tuple(i.name for i in self.inputs)

    @property
    def output_names(self) -> tuple[str, ...]:
        return tuple(o.name for o in self.outputs)

    def input_index(self, name: str) -> int:
        """Index of the input called ``name``; IRError naming the valid names otherwise."""
        for i, inp in enumerate(self.inputs):
            if inp.name == name:
                return i
        raise IRError(f"unknown input {name!r}; inputs are: {', '.join(self.input_names)}")

    def memo(self, key: str, build: Callable[[], T]) -> T:
        """``build()``, computed once per policy and kept under ``key``.

        A policy is immutable, so anything derived from it (the leaf table, routing arrays,
        the verifier's leaf boxes) can be kept beside it. Keys name their layer
        (``"ir.leaf_table"``, ``"verify.…"``) so layers cannot collide.
        """
        try:
            return cast(T, self._cache[key])
        except KeyError:
            value = self._cache[key] = build()
            return value

    def leaf_ids(self) -> tuple[int, ...]:
        """Node ids of all leaves, in node order (computed once per policy)."""
        return self.memo(
            "ir.leaf_ids",
            lambda: tuple(i for i, n in enumerate(self.nodes) if type(n) is not Split),
        )

    # Jupyter display. The IR is the bottom layer: ``icct.ir`` never imports ``export`` when
    # it is loaded (that would make every import of the IR pay for Graphviz and the
    # verifier, and tie the layers in a cycle). The picture is drawn by a lazy import on
    # first display instead of a hook that ``export`` registers on import, so that a
    # notebook that only imported ``icct.ir`` shows the tree too.

    def _repr_svg_(self) -> str | None:
        """The tree as SVG (None without Graphviz's dot: Jupyter then shows the next form)."""
        from icct.review.notebook import policy_svg

        return policy_svg(self)

    def _repr_html_(self) -> str:
        """The tree's picture, its inputs with their domains, its outputs and sha256."""
        from icct.review.notebook import policy_html

        return policy_html(self)

    def replace(self, **changes: Any) -> Policy:
        """A new validated policy with some fields changed (metadata is kept unless given)."""
        fields = {
            "name": self.name,
            "inputs": self.inputs,
            "outputs": self.outputs,
            "nodes": self.nodes,
            "actions": self.actions,
            "description": self.description,
            "metadata": thaw(self.metadata),
        }
        fields.update(changes)
        return Policy(**fields)
