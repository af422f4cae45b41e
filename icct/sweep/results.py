"""A sweep's outputs from its trial records: ``results.csv`` (one row per trial),
``summary.md`` (median, IQR and range per configuration beside Table 7.1) and
``pareto.png`` (return against active parameters).

"Return" is the mean final return of the IR policy over the evaluation episodes
(``return_ir``); an MLP actor has no IR policy, so its ``return_torch`` stands in. For PNT
trials both columns are held-out accuracies (the IR policy's, the PNT's own).
"""

from __future__ import annotations

import csv
import io
import statistics
from collections.abc import Sequence
from pathlib import Path
from typing import Any

from ..display import printable
from ..files import write_atomic, write_text_atomic
from .spec import Trial
from .table71 import table_row
from .trial import base_record

COLUMNS = (
    "env",
    "algo",
    "leaves",
    "features",
    "seed",
    "steps",
    "return_ir",
    "return_torch",
    "active_parameters",
    "seconds",
    "run_dir",
    "status",
    "error",
)


def rows(
    out: str | Path, trials: Sequence[Trial], records: dict[str, dict[str, Any]]
) -> list[dict[str, Any]]:
    """One row per trial, in the sweep's order; a trial without a record is "not run"."""
    table = []
    for trial in trials:
        record = records.get(trial.name)
        if record is None:
            record = {**base_record(trial, out), "status": "not run"}
        table.append(record)
    return table


def write_csv(path: Path, table: list[dict[str, Any]]) -> None:
    buf = io.StringIO()
    writer = csv.writer(buf, lineterminator="\n")
    writer.writerow(COLUMNS)
    for row in table:
        writer.writerow([printable(str(row[c])) for c in COLUMNS])  # floats: repr, exact
    write_text_atomic(path, buf.getvalue())


def metric(row: dict[str, Any]) -> float | None:
    """The return a row is judged by (``return_ir``, else ``return_torch``), or None."""
    for key in ("return_ir", "return_torch"):
        if isinstance(row.get(key), float):
            return row[key]
    return None


class Group:
    """The trials of one configuration (all settings but the seed)."""

    def __init__(self, trial: Trial) -> None:
        self.trial = trial
        self.env = trial.settings.get("env_id") or f"pnt/{trial.settings['dataset']}"
        self.label = trial.label.rsplit(" seed ", 1)[0]
        self.rows: list[dict[str, Any]] = []

    @property
    def ok(self) -> list[dict[str, Any]]:
        return [r for r in self.rows if r["status"] == "ok" and metric(r) is not None]


def groups(trials: Sequence[Trial], table: list[dict[str, Any]]) -> list[Group]:
    by: dict[str, Group] = {}
    for trial, row in zip(trials, table, strict=True):
        by.setdefault(trial.group, Group(trial)).rows.append(row)
    return list(by.values())


def quartiles(values: list[float]) -> tuple[float, float, float]:
    """First quartile, median, third quartile (inclusive method: within the data)."""
    if len(values) == 1:
        return values[0], values[0], values[0]
    q1, q2, q3 = statistics.quantiles(values, n=4, method="inclusive")
    return q1, q2, q3


def summary_markdown(trials: Sequence[Trial], table: list[dict[str, Any]]) -> str:
    lines = [
        "# Sweep summary",
        "",
        "Per configuration over its seeds: the return (IR policy, mean over the final "
        "evaluation episodes; MLP actors: the torch model; PNT: held-out accuracy) as "
        "median [IQR: first-third quartile] (min-max), the median active parameters "
        "and the median seconds per trial. Active parameters count the exported tree "
        "(2 per split, 1 per constant output, 1 + 2 per linear term); Table 7.1 counts "
        "3 per decision node (it adds the steepness), so its numbers are (leaves - 1) "
        "higher for the same tree. Table 7.1 (dissertation, chapter 7.7): mean ± "
        "standard error over 5 seeds, with its own leaves and budget; a distilled tree "
        "stands beside the SAC-trained row of its shape (the table has no distilled ICCT).",
        "",
        "| environment | configuration | trials ok | return: median [IQR] (min-max) "
        "| active parameters | seconds | Table 7.1 |",
        "|---|---|---|---|---|---|---|",
    ]
    for g in groups(trials, table):
        ok = g.ok
        ret = _spread([m for r in ok if (m := metric(r)) is not None])  # ok rows all have one
        params = _median(
            [float(r["active_parameters"]) for r in ok if r["active_parameters"] != ""], "{:.0f}"
        )
        secs = _median([float(r["seconds"]) for r in ok], "{:.0f}")
        paper = table_row(g.trial.kind, g.trial.settings)
        cite = (
            ""
            if paper is None
            else (
                ("SAC-trained " if g.trial.kind == "distill" else "")
                + f"{paper.method}: {paper.mean:.1f} ± {paper.stderr:.1f} ("
                + (f"{paper.leaves} leaves, " if paper.leaves else "")
                + f"{paper.params} params)"
            )
        )
        lines.append(
            f"| {_cell(g.env)} | {_cell(g.label)} | {len(ok)}/{len(g.rows)} | {ret} "
            f"| {params} | {secs} | {cite} |"
        )
    failed = [r for r in table if r["status"] != "ok"]
    if failed:
        lines += ["", "## Trials without a result", ""]
        lines += [
            f"- {_cell(r['label'])} on {_cell(r['env'])}: {r['status']}"
            + (f": {_cell(r['error'])}" if r["error"] else "")
            for r in failed
        ]
    return "\n".join(lines) + "\n"


def _spread(values: list[float]) -> str:
    if not values:
        return "-"
    q1, q2, q3 = quartiles(values)
    return f"{q2:.1f} [{q1:.1f}-{q3:.1f}] ({min(values):.1f}-{max(values):.1f})"


def _median(values: list[float], form: str) -> str:
    return form.format(statistics.median(values)) if values else "-"


def _cell(text: str) -> str:
    return printable(str(text)).replace("|", "\\|")


def pareto_png(trials: Sequence[Trial], table: list[dict[str, Any]]) -> bytes:
    """One panel per environment: every trial's return against its active parameters,
    each configuration's median with its IQR as error bars, the configurations on the
    Pareto front (no other has fewer parameters and a higher median return) joined, and
    Table 7.1's point for the configurations it has."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    by_env: dict[str, list[Group]] = {}
    for g in groups(trials, table):
        if g.ok:
            by_env.setdefault(g.env, []).append(g)
    n = max(len(by_env), 1)
    fig, axes = plt.subplots(1, n, figsize=(5.5 * n, 4.2), dpi=100, squeeze=False)
    for ax, (env, gs) in zip(axes[0], by_env.items(), strict=False):
        medians = []
        for i, g in enumerate(gs):
            color = f"C{i % 10}"
            xs = [float(r["active_parameters"]) for r in g.ok]
            ys = [float(m) for r in g.ok if (m := metric(r)) is not None]  # all, as above
            ax.scatter(xs, ys, s=14, alpha=0.45, color=color)
            (x1, x2, x3), (y1, y2, y3) = quartiles(xs), quartiles(ys)
            ax.errorbar(
                [x2],
                [y2],
                xerr=[[x2 - x1], [x3 - x2]],
                yerr=[[y2 - y1], [y3 - y2]],
                fmt="o",
                ms=7,
                color=color,
                capsize=3,
                label=f"{printable(g.label)} (n={len(ys)})",
            )
            medians.append((x2, y2))
            paper = table_row(g.trial.kind, g.trial.settings)
            if paper is not None:
                ax.scatter(
                    [paper.params],
                    [paper.mean],
                    marker="D",
                    facecolors="none",
                    edgecolors=color,
                    s=45,
                )
        front = _front(medians)
        if len(front) > 1:
            ax.plot(
                *zip(*front, strict=True),
                color="gray",
                lw=1,
                ls="--",
                zorder=0,
                label="Pareto front (medians)",
            )
        xs_all = [x for x, _ in medians]
        if xs_all and max(xs_all) > 10 * max(min(xs_all), 1):
            ax.set_xscale("log")
        ax.set(
            title=printable(env),
            xlabel="active parameters",
            ylabel="accuracy" if env.startswith("pnt/") else "return (final evaluation)",
        )
        ax.grid(alpha=0.3)
        ax.legend(fontsize=7, loc="lower right")
    if not by_env:
        axes[0][0].text(0.5, 0.5, "no finished trial", ha="center", va="center")
    fig.text(
        0.01,
        0.01,
        "hollow diamonds: Table 7.1 (dissertation; its leaves, budget and parameter count)",
        fontsize=7,
    )
    fig.tight_layout(rect=(0, 0.03, 1, 1))
    buf = io.BytesIO()
    fig.savefig(buf, format="png")
    plt.close(fig)
    return buf.getvalue()


def _front(points: list[tuple[float, float]]) -> list[tuple[float, float]]:
    """The points no other beats on both axes (fewer parameters, higher return)."""
    best = -float("inf")
    front = []
    for x, y in sorted(points, key=lambda p: (p[0], -p[1])):
        if y > best:
            front.append((x, y))
            best = y
    return front


def write_outputs(
    out: str | Path, trials: Sequence[Trial], records: dict[str, dict[str, Any]], plots: bool = True
) -> None:
    """results.csv, and (``plots``) summary.md and pareto.png, each written atomically."""
    out = Path(out)
    table = rows(out, trials, records)
    write_csv(out / "results.csv", table)
    if plots:
        write_text_atomic(out / "summary.md", summary_markdown(trials, table))
        write_atomic(out / "pareto.png", pareto_png(trials, table))
