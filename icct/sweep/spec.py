"""SWEEP.toml: which trials a sweep runs, read and checked without torch or Ray.

A sweep file holds one grid at its top level, or ``[[grid]]`` tables whose keys override
the top level's (a Table 7.1 row per grid). A grid names ``kind`` (``train``, the default;
``distill``; ``pnt``), the settings shared by its trials, and lists that are crossed:

- ``train``: ``env``, ``algo``, ``steps``, ``actor`` and any other ``icct.recipe.TrainConfig``
  setting (``eval_every``, ``l1``, ``learning_starts``, ...); lists ``leaves``, ``features``
  (whole numbers or ``"all"``) and ``seeds``. ``actor = "mlp"`` takes no leaves or features.
- ``distill``: ``env``, ``expert`` and the ``icct.recipe.DistillConfig`` settings; lists
  ``leaves``, ``features``, ``seeds``.
- ``pnt``: lists ``datasets`` and ``seeds``; ``quick``, ``epochs``, ``restarts``,
  ``baselines``.

Every key, type, list and environment id is checked here, so a bad file ends with one
error before Ray starts and before anything is written. Settings whose bounds only the
learners know (a learning rate <= 0) are checked by ``check_trials``, which imports torch.
"""

from __future__ import annotations

import hashlib
import itertools
import json
import math
import re
import tomllib
import typing
from dataclasses import dataclass, field, fields
from pathlib import Path
from types import UnionType
from typing import Any

from ..errors import IcctError
from ..files import read_bytes
from ..recipe import ALGOS, DistillConfig, TrainConfig

KINDS = ("train", "distill", "pnt")
PNT_DATASETS = ("lowdim", "scheduling", "taxi")  # icct.pnt.runs.dataset_names() (torch)
PNT_SETTINGS: dict[str, type] = {"quick": bool, "epochs": int, "restarts": int, "baselines": bool}
_CROSSED = {
    "train": ("leaves", "features", "seeds"),
    "distill": ("leaves", "features", "seeds"),
    "pnt": ("datasets", "seeds"),
}
_SAFE = re.compile(r"[^A-Za-z0-9._-]+")


class SweepError(IcctError):
    """A sweep file, or a sweep directory, that cannot be used."""


@dataclass(frozen=True)
class Trial:
    """One run of a sweep: ``settings`` are the keyword arguments of its config
    (TrainConfig, DistillConfig, or icct.pnt.runs.train_run's); ``group`` names the
    configuration it repeats over seeds (the summary's and the plot's unit)."""

    kind: str
    settings: dict[str, Any] = field(hash=False)
    name: str
    group: str
    label: str

    def as_dict(self) -> dict[str, Any]:
        return {
            "kind": self.kind,
            "settings": self.settings,
            "name": self.name,
            "group": self.group,
            "label": self.label,
        }

    @staticmethod
    def from_dict(data: dict[str, Any]) -> Trial:
        return Trial(data["kind"], data["settings"], data["name"], data["group"], data["label"])


def parse_sweep(path: str | Path) -> list[Trial]:
    """The trials of the sweep file at ``path``, in file order; SweepError naming the
    first problem (OSError when it cannot be read)."""
    try:
        doc = tomllib.loads(read_bytes(path).decode("utf-8"))
    except UnicodeDecodeError:
        raise SweepError(f"{str(path)!r} is not UTF-8 text") from None
    except tomllib.TOMLDecodeError as exc:
        raise SweepError(f"{str(path)!r} is not valid TOML: {exc}") from None
    return parse_doc(doc)


def parse_doc(doc: dict[str, Any]) -> list[Trial]:
    """The trials of a parsed sweep document (see the module's docstring)."""
    doc = dict(doc)
    grids = doc.pop("grid", None)
    tables: list[tuple[dict[str, Any], str]]
    if grids is None:
        tables = [({}, "the sweep")]
    elif not isinstance(grids, list) or not grids or not all(isinstance(g, dict) for g in grids):
        raise SweepError("grid must be one or more [[grid]] tables")
    else:
        tables = [(g, f"grid {i + 1}") for i, g in enumerate(grids)]
    trials: list[Trial] = []
    seen: dict[str, str] = {}
    for grid, where in tables:
        for trial in _grid({**doc, **grid}, where):
            if trial.name in seen:
                raise SweepError(f"{where} repeats a trial of {seen[trial.name]} ({trial.label})")
            seen[trial.name] = where
            trials.append(trial)
    return trials


def _grid(table: dict[str, Any], where: str) -> list[Trial]:
    kind = table.pop("kind", "train")
    if kind not in KINDS:
        raise SweepError(f"{where}: kind must be one of {', '.join(KINDS)}, got {_show(kind)}")
    crossed = _CROSSED[kind]
    if kind == "train" and table.get("actor") == "mlp":
        crossed = _without(table, crossed, ("leaves", "features"), "actor = 'mlp'", where)
    elif kind == "train" and table.get("algo") == "ppo":
        crossed = _without(
            table, crossed, ("features",), "algo = 'ppo' (IDCT leaves are categorical)", where
        )
    lists = {key: _list(table.pop(key, None), key, where) for key in crossed}
    if kind == "pnt":
        settings = _settings(table, PNT_SETTINGS, where, kind)
    else:
        cls = TrainConfig if kind == "train" else DistillConfig
        settings = _settings(table, _config_types(cls), where, kind)
        _check_env(settings, where)
        if kind == "train" and settings.get("algo", "sac") not in ALGOS:
            raise SweepError(
                f"{where}: algo must be one of {', '.join(ALGOS)}, got {_show(settings['algo'])}"
            )
        if kind == "distill" and "expert" not in settings:
            raise SweepError(
                f"{where}: kind = 'distill' needs expert (a model file or module:function)"
            )
    trials = []
    for values in itertools.product(*(lists[k] for k in crossed)):
        chosen = dict(zip(crossed, values, strict=True))
        trials.append(_trial(kind, {**settings, **_renamed(chosen)}))
    return trials


def _without(
    table: dict[str, Any], crossed: tuple[str, ...], unused: tuple[str, ...], what: str, where: str
) -> tuple[str, ...]:
    """``crossed`` less the ``unused`` lists, which ``table`` must not give."""
    given = [k for k in unused if k in table]
    if given:
        raise SweepError(f"{where}: {' and '.join(given)} do not apply to {what}")
    return tuple(k for k in crossed if k not in unused)


def _renamed(chosen: dict[str, Any]) -> dict[str, Any]:
    """The crossed lists' values under their config names (``seeds`` -> ``seed``, ...)."""
    names = {"seeds": "seed", "datasets": "dataset"}
    return {names.get(k, k): (None if v == "all" else v) for k, v in chosen.items()}


def _list(value: Any, key: str, where: str) -> list[Any]:
    if value is None:
        raise SweepError(f"{where}: {key} is missing (a list of values to cross)")
    if not isinstance(value, list):
        raise SweepError(f"{where}: {key} must be a list, got {_show(value)}")
    if not value:
        raise SweepError(f"{where}: {key} is an empty list")
    for v in value:
        ok = {
            "leaves": _whole(v) and v >= 1 and not v & (v - 1),
            "features": v == "all" or (_whole(v) and v >= 0),
            "seeds": _whole(v) and v >= 0,
            "datasets": v in PNT_DATASETS,
        }[key]
        if not ok:
            want = {
                "leaves": "powers of two (1, 2, 4, 8, ...)",
                "features": "whole numbers >= 0 or 'all'",
                "seeds": "whole numbers >= 0",
                "datasets": ", ".join(PNT_DATASETS),
            }[key]
            raise SweepError(f"{where}: {key} must hold {want}, got {_show(v)}")
    if len(set(map(str, value))) < len(value):
        raise SweepError(f"{where}: {key} repeats a value: {_show(value)}")
    return value


def _whole(v: Any) -> bool:
    return isinstance(v, int) and not isinstance(v, bool)


def _config_types(cls: type) -> dict[str, Any]:
    """The settings a sweep may give for ``cls``: its fields but the crossed ones (and a
    distillation's algo, which follows from the action space)."""
    hints = typing.get_type_hints(cls)
    skip = {"leaves", "features", "seed"} | ({"algo"} if cls is DistillConfig else set())
    return {f.name: hints[f.name] for f in fields(cls) if f.name not in skip}


def _settings(
    table: dict[str, Any], types: dict[str, Any], where: str, kind: str
) -> dict[str, Any]:
    names = {"env_id": "env"}  # TOML key -> config field
    keys = {names.get(k, k): k for k in types}
    out: dict[str, Any] = {}
    for key, value in table.items():
        if key not in keys:
            allowed = sorted([*keys, *_CROSSED[kind]])
            raise SweepError(
                f"{where}: unknown key {_show(key)} for kind = {kind!r} (known: "
                f"{', '.join(allowed)})"
            )
        name = keys[key]
        out[name] = _typed(value, types[name], key, where)
    if kind != "pnt" and "env_id" not in out:
        raise SweepError(f"{where}: env is missing (a Gymnasium environment id)")
    return out


def _typed(value: Any, hint: Any, key: str, where: str) -> Any:
    """``value`` as the config field's type (TOML has no null: ``X | None`` takes an X)."""
    if isinstance(hint, UnionType):
        hint = next(h for h in typing.get_args(hint) if h is not type(None))
    if typing.get_origin(hint) is tuple:
        if isinstance(value, list) and value and all(_whole(v) for v in value):
            return list(value)
        raise SweepError(f"{where}: {key} must be a list of whole numbers, got {_show(value)}")
    number = _whole(value) or isinstance(value, float)
    ok = {
        bool: isinstance(value, bool),
        str: isinstance(value, str),
        int: _whole(value),
        float: number and math.isfinite(value),
    }.get(hint, False)
    if not ok:
        want = {
            bool: "true or false",
            str: "a string",
            int: "a whole number",
            float: "a finite number",
        }[hint]
        raise SweepError(f"{where}: {key} must be {want}, got {_show(value)}")
    return float(value) if hint is float else value


def _check_env(settings: dict[str, Any], where: str) -> None:
    import gymnasium  # light; the simulators load only when an environment is made

    import envs  # noqa: F401  (registers the icct/... ids)

    env = settings["env_id"]
    if env not in gymnasium.registry:
        near = [i for i in gymnasium.registry if i.lower().endswith(env.lower().split("/")[-1])]
        hint = f" (did you mean {near[0]!r}?)" if near else ""
        raise SweepError(f"{where}: unknown environment {_show(env)}{hint}")


def _trial(kind: str, settings: dict[str, Any]) -> Trial:
    key = json.dumps({"kind": kind, **settings}, sort_keys=True)
    seedless = json.dumps(
        {"kind": kind, **{k: v for k, v in settings.items() if k != "seed"}}, sort_keys=True
    )
    digest = hashlib.sha256(key.encode()).hexdigest()[:8]
    group = hashlib.sha256(seedless.encode()).hexdigest()[:8]
    label = describe(kind, settings)
    where = settings.get("env_id") or f"pnt-{settings['dataset']}"
    name = _SAFE.sub("_", f"{where}-{label.replace(' ', '')}")[:80] + f"-{digest}"
    return Trial(kind, settings, name, group, label)


def describe(kind: str, settings: dict[str, Any]) -> str:
    """A short label of a trial's configuration (without the environment), e.g.
    ``sac L4 F2 seed 0``."""
    seed = f"seed {settings['seed']}"
    if kind == "pnt":
        return f"pnt {settings['dataset']} {seed}"
    features = settings.get("features", 2)
    f = "Fall" if features is None else f"F{features}"
    if kind == "distill":
        return f"distill L{settings.get('leaves', 4)} {f} {seed}"
    algo = settings.get("algo", "sac")
    if settings.get("actor") == "mlp":
        return f"{algo} mlp {seed}"
    tree = f"L{settings.get('leaves', 4)}" if algo == "ppo" else f"L{settings.get('leaves', 4)} {f}"
    l1 = f" l1={settings['l1']:g}" if settings.get("l1") else ""
    return f"{algo} {tree}{l1} {seed}"


def check_trials(trials: list[Trial]) -> None:
    """Each trial's settings through its config's own ``check`` (imports torch): a bad
    value ends the sweep before Ray starts instead of failing every trial."""
    from ..train import TrainError

    for trial in trials:
        if trial.kind == "pnt":
            restarts = trial.settings.get("restarts")
            epochs = trial.settings.get("epochs")
            for name, value in (("restarts", restarts), ("epochs", epochs)):
                if value is not None and value < 1:
                    raise SweepError(f"{name} must be at least 1, got {value}")
            continue
        cls = TrainConfig if trial.kind == "train" else DistillConfig
        try:
            cls(**trial.settings).check()
        except TrainError as exc:
            raise SweepError(f"{trial.label} on {trial.settings['env_id']}: {exc}") from None


def _show(value: Any) -> str:
    text = json.dumps(value, ensure_ascii=False)
    return text if len(text) <= 60 else text[:57] + "..."
