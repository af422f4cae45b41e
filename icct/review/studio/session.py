"""The studio's working state, without the web stack: the original policy, the history of
edits (for undo/redo), re-verification after each edit, saving with provenance.

Every policy the studio accepts is a validated IR; an invalid one (or one the property file
no longer fits) is refused with a ``StudioError`` and changes nothing. The session reads
no file after start: the property file's text is read once by the caller, and the only
file it writes is ``save_path``.
"""

from __future__ import annotations

import base64
import threading
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from icct.ir import IRError, Policy, digest, dump, loads, to_document
from icct.ir.model import thaw
from verify import PropertyError, PropertySet, loads_properties

from ...errors import IcctError
from .. import plots
from ..analysis import analyse, compare
from ..edits import diff
from ..picture import tree_svg

PLOT_CACHE = 16  # output maps kept (PNG bytes, about 40 kB each)


class StudioError(IcctError):
    """A refused request: the HTTP status and one line saying why."""

    def __init__(self, status: int, message: str) -> None:
        super().__init__(message)
        self.status = status
        self.message = message


@dataclass
class State:
    """One policy in the history, its analysis, and the changes from the state before."""

    policy: Policy
    properties: PropertySet | None
    analysis: dict[str, Any]
    changes: list[dict[str, Any]] = field(default_factory=list)


def default_save_path(policy_path: str | Path) -> Path:
    """``examples/p.json`` -> ``examples/p.edited.json``."""
    p = Path(policy_path)
    return p.with_name(f"{p.stem}.edited.json")


class Session:
    """The studio's state; every method is safe to call from several threads."""

    def __init__(
        self,
        policy: Policy,
        *,
        props_text: str | None = None,
        props_source: str | None = None,
        save_path: str | Path,
        source: str | None = None,
        env_id: str | None = None,
        method: str = "auto",
    ) -> None:
        self._lock = threading.Lock()
        self.props_text, self.props_source = props_text, props_source
        self.save_path, self.source, self.env_id, self.method = (
            Path(save_path),
            source,
            env_id,
            method,
        )
        first = self._state(policy, [])
        self.history: list[State] = [first]
        self.index = 0
        self._pictures: dict[str, tuple[str | None, str | None]] = {}
        self._plots: dict[tuple[str, str | None, str | None, str | None], bytes] = {}
        self._trace: Any = None

    # ------------------------------------------------------------------ state

    @property
    def original(self) -> State:
        return self.history[0]

    @property
    def current(self) -> State:
        return self.history[self.index]

    def _properties(self, policy: Policy) -> PropertySet | None:
        if self.props_text is None:
            return None
        try:
            return loads_properties(policy, self.props_text, source=self.props_source)
        except PropertyError as exc:
            raise StudioError(
                422, f"the property file does not fit the edited policy: {exc}"
            ) from None

    def _state(self, policy: Policy, changes: list[dict[str, Any]]) -> State:
        props = self._properties(policy)
        try:
            doc = analyse(policy, props, method=self.method)
        except (IRError, PropertyError) as exc:
            raise StudioError(422, str(exc)) from None
        return State(policy, props, doc, changes)

    def _picture(self, state: State) -> tuple[str | None, str | None]:
        sha = state.analysis["sha256"]
        if sha not in self._pictures:
            self._pictures[sha] = tree_svg(state.policy)
        return self._pictures[sha]

    def _view(self) -> dict[str, Any]:
        state, original = self.current, self.original
        svg, why = self._picture(state)
        tree = diff(original.policy, state.policy).to_json()
        return {
            **state.analysis,
            "changes": {**compare(original.analysis, state.analysis), "tree": tree},
            "original": {
                "sha256": original.analysis["sha256"],
                "properties": {p["name"]: p["status"] for p in original.analysis["properties"]},
                "bounds": original.analysis["bounds"],
            },
            "edits": self.edits(),
            "can_undo": self.index > 0,
            "can_redo": self.index < len(self.history) - 1,
            "picture": svg,
            "picture_note": why,
            "inputs": list(state.policy.input_names),
            "plot_axes": list(plots.default_axes(state.policy))
            if len(state.policy.inputs) >= 2
            else None,
            "outputs": [] if state.policy.is_discrete else list(state.policy.output_names),
            "env": self.env_id,
            "save_path": str(self.save_path),
            "source": self.source,
            "properties_source": self.props_source,
        }

    def view(self) -> dict[str, Any]:
        """The working policy's analysis and everything the page shows beside it."""
        with self._lock:
            return self._view()

    def policy_document(self) -> dict[str, Any]:
        """The working IR as its JSON value."""
        with self._lock:
            return to_document(self.current.policy)

    def edits(self) -> list[dict[str, Any]]:
        """Every change from the original to the working policy, edit by edit (undone
        edits excluded)."""
        return [
            {"edit": k, **c}
            for k, s in enumerate(self.history[1 : self.index + 1], 1)
            for c in s.changes
        ]

    # ------------------------------------------------------------------ editing

    def submit(self, body: bytes) -> dict[str, Any]:
        """Make the IR in ``body`` (JSON text) the working policy and re-verify it.
        StudioError 422 (nothing changes) when it is not a valid IR or the property
        file does not fit it."""
        try:
            policy = loads(body)
        except IRError as exc:
            raise StudioError(422, f"invalid policy: {exc}") from None
        with self._lock:
            current = self.current
            if digest(policy) == current.analysis["sha256"]:
                return self._view()
            changes = [c.to_json() for c in diff(current.policy, policy).changes]
            state = self._state(policy, changes)
            del self.history[self.index + 1 :]
            self.history.append(state)
            self.index += 1
            return self._view()

    def undo(self) -> dict[str, Any]:
        with self._lock:
            if self.index == 0:
                raise StudioError(409, "nothing to undo")
            self.index -= 1
            return self._view()

    def redo(self) -> dict[str, Any]:
        with self._lock:
            if self.index == len(self.history) - 1:
                raise StudioError(409, "nothing to redo")
            self.index += 1
            return self._view()

    def saved_policy(self) -> Policy:
        """The working policy with its provenance: ``metadata.edited_from`` (the sha256 of
        the policy the studio opened) and ``metadata.edits`` (the changes, edit by edit)."""
        with self._lock:
            policy = self.current.policy
            metadata = thaw(policy.metadata)
            metadata["edited_from"] = self.original.analysis["sha256"]
            metadata["edits"] = self.edits()
            return policy.replace(metadata=metadata)

    def save(self) -> dict[str, Any]:
        """Write the working policy (with provenance) atomically to ``save_path``."""
        policy = self.saved_policy()
        try:
            dump(policy, self.save_path)
        except OSError as exc:
            raise StudioError(
                500, f"cannot write {str(self.save_path)!r}: {exc.strerror or exc}"
            ) from None
        return {
            "path": str(self.save_path),
            "sha256": digest(policy),
            "edited_from": policy.metadata["edited_from"],
            "edits": len(policy.metadata["edits"]),
        }

    # ------------------------------------------------------------------ pictures

    def plot(self, x: str | None, y: str | None, output: str | None) -> bytes:
        """PNG of the working policy's output map over inputs x and y (defaults: the two
        the tree uses most), counterexamples marked; the last few are kept, so undo and
        redo redraw at once."""
        with self._lock:
            state = self.current
            policy = state.policy
            key = (state.analysis["sha256"], x, y, output)
            if key in self._plots:
                return self._plots[key]
            try:
                if x is None or y is None:
                    x, y = plots.default_axes(policy)
                marks = [
                    plots.Mark(
                        p["name"], [p["counterexample"][n] or 0.0 for n in policy.input_names]
                    )
                    for p in state.analysis["properties"]
                    if p["counterexample"]
                ]
                fig = plots.output_map(policy, x, y, output=output or None, marks=marks)
            except IRError as exc:
                raise StudioError(422, str(exc)) from None
            data = plots.png(fig)
            if len(self._plots) >= PLOT_CACHE:
                del self._plots[next(iter(self._plots))]
            self._plots[key] = data
            return data

    def rollout(self, episodes: int, seed: int = 0) -> dict[str, Any]:
        """Episodes of the working policy in the session's environment: the summary and
        the trace picture (a PNG data URI)."""
        if self.env_id is None:
            raise StudioError(409, "the studio was started without --env")
        if not 1 <= episodes <= 100:
            raise StudioError(422, f"episodes must be 1..100, got {episodes}")
        from ...train import TrainError
        from ...train.rollout import record

        with self._lock:
            try:
                trace = record(self.current.policy, self.env_id, episodes, seed)
            except (TrainError, ValueError) as exc:
                raise StudioError(422, str(exc)) from None
            self._trace = trace
            image = base64.b64encode(plots.png(plots.trace_plot(trace))).decode("ascii")
            return {**trace.summary(), "plot": f"data:image/png;base64,{image}"}

    def report(self) -> str:
        """The HTML report of the working policy (with the last rollout of this policy)."""
        from ..report import build_report

        with self._lock:
            state = self.current
            trace = (
                self._trace
                if self._trace is not None
                and digest(self._trace.policy) == state.analysis["sha256"]
                else None
            )
            return build_report(
                state.policy,
                properties=state.properties,
                analysis=state.analysis,
                source=self.source,
                trace=trace,
            )
