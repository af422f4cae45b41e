"""Running a sweep's trials as Ray Tune trials, locally or on a cluster.

Layout of the sweep directory DIR::

    DIR/sweep.json       the trials (settings, names) of the sweep
    DIR/runs/NAME/       each trial's run directory (the files of icct train / distill / pnt)
    DIR/trials/NAME.json each finished trial's row (written by the trial once its run is
                         complete; status "ok" or "error")
    DIR/ray/             Ray Tune's storage_path (its experiment state and trial logs)
    DIR/results.csv      one row per trial (rewritten after every trial)
    DIR/summary.md, DIR/pareto.png   written at the end

``--resume`` does not rely on Tune's own restore: a trial is finished when its record says
"ok", so a resumed sweep runs exactly the trials without one (never run, failed, or killed
while running; a killed trial's partial run directory is removed first). That works the
same after a kill -9 of the driver, a crash of the machine, or an edited SWEEP.toml that
adds seeds. On a cluster (``--address``), DIR must be on storage every node sees (as
Tune's storage_path must) and icct must be installed on every node.
"""

from __future__ import annotations

import json
import logging
import os
import shutil
import sys
import time
from collections.abc import Sequence
from pathlib import Path
from typing import Any, TextIO

from ..display import printable
from ..files import write_text_atomic
from .results import metric, write_outputs
from .spec import SweepError, Trial
from .trial import TRIALS, read_record, record_path, run_dir, write_record

INSTALL_HINT = "pip install 'icct[sweep]'"
# Ray's own output stays off the user's terminal: no new-style Tune tables, no logger files
# per trial (results.csv is ours), no deprecation chatter about accelerators.
RAY_ENV = {
    "RAY_AIR_NEW_OUTPUT": "0",
    "TUNE_DISABLE_AUTO_CALLBACK_LOGGERS": "1",
    "RAY_ACCEL_ENV_VAR_OVERRIDE_ON_ZERO": "0",
    "RAY_DEDUP_LOGS": "0",
    "TUNE_WARN_EXCESSIVE_EXPERIMENT_CHECKPOINT_SYNC_THRESHOLD_S": "100000",
}


def import_ray() -> tuple[Any, Any]:
    """``ray`` and ``ray.tune``; SweepError saying how to install them when missing."""
    for key, value in RAY_ENV.items():
        os.environ.setdefault(key, value)
    try:
        import ray
        from ray import tune
    except ImportError as exc:
        raise SweepError(
            f"icct sweep runs its trials on Ray Tune, which is not installed "
            f"({exc.name or exc}): {INSTALL_HINT}"
        ) from None
    return ray, tune


def prepare(out: Path, trials: Sequence[Trial], resume: bool) -> list[Trial]:
    """Check DIR (nothing is written when it cannot be used), record the sweep, and return
    the trials still to run (all of them for a new sweep)."""
    state = out / "sweep.json"
    if out.exists() and not out.is_dir():
        raise SweepError(f"{str(out)!r} exists and is not a directory")
    if resume and not state.is_file():
        raise SweepError(
            f"{str(out)!r} holds no sweep to resume (no sweep.json); run "
            f"without --resume to start one"
        )
    if not resume and out.exists() and any(out.iterdir()):
        what = "a sweep: add --resume to continue it" if state.is_file() else "files"
        raise SweepError(f"{str(out)!r} already holds {what}, or choose another -o")
    out.mkdir(parents=True, exist_ok=True)
    (out / TRIALS).mkdir(exist_ok=True)
    write_text_atomic(state, json.dumps({"trials": [t.as_dict() for t in trials]}, indent=2) + "\n")
    todo = []
    for trial in trials:
        record = read_record(out, trial)
        if record is not None and record.get("status") == "ok":
            continue
        shutil.rmtree(run_dir(out, trial), ignore_errors=True)  # a killed or failed attempt
        record_path(out, trial).unlink(missing_ok=True)
        todo.append(trial)
    return todo


class Reporter:
    """One line per finished trial on ``stream`` with the overall bar, count and an
    estimate of the time left; results.csv rewritten after each."""

    def __init__(
        self, out: Path, trials: Sequence[Trial], todo: Sequence[Trial], stream: TextIO | None
    ) -> None:
        self.out, self.trials, self.stream = out, list(trials), stream
        self.by_name = {t.name: t for t in todo}
        self.total, self.done = len(trials), len(trials) - len(todo)
        self.first, self.start = self.done, time.perf_counter()
        self.seen: set[str] = set()

    def __getstate__(self) -> dict[str, Any]:
        """Tune pickles its callbacks with the experiment state: not the stream."""
        return {**self.__dict__, "stream": None}

    def finished(self, name: str, error: str | None = None) -> None:
        """Trial ``name`` ended (``error``: how Ray reports a trial that did not return)."""
        trial = self.by_name.get(name)
        if trial is None or name in self.seen:
            return
        self.seen.add(name)
        record = read_record(self.out, trial)
        if record is None:  # the worker died before writing its record
            from .trial import base_record

            record = {
                **base_record(trial, self.out),
                "status": "error",
                "error": " ".join((error or "the trial's Ray worker failed").split()),
            }
            write_record(self.out, trial, record)
        self.done += 1
        self._line(trial, record)
        write_outputs(self.out, self.trials, records(self.out, self.trials), plots=False)

    def _line(self, trial: Trial, record: dict[str, Any]) -> None:
        if self.stream is None:
            return
        filled = 20 * self.done // max(self.total, 1)
        ran = self.done - self.first
        left = self.total - self.done
        eta = (
            ""
            if not left or not ran
            else f", ~{_duration((time.perf_counter() - self.start) / ran * left)} left"
        )
        head = f"sweep [{'#' * filled}{'.' * (20 - filled)}] {self.done}/{self.total}{eta}"
        what = f"{record['env']} {trial.label}"
        if record["status"] == "ok":
            ret = metric(record)
            which = "IR" if isinstance(record["return_ir"], float) else "torch"
            text = (
                f"ok {what}: return {ret:.1f} ({which}), {record['active_parameters']} "
                f"active parameters, {record['seconds']:.0f} s"
            )
        else:
            text = f"FAILED {what}: {record['error']}"
        self.stream.write(printable(f"{head} | {text}") + "\n")
        self.stream.flush()


def records(out: Path, trials: Sequence[Trial]) -> dict[str, dict[str, Any]]:
    found = {}
    for trial in trials:
        record = read_record(out, trial)
        if record is not None:
            found[trial.name] = record
    return found


def _duration(seconds: float) -> str:
    return f"{seconds:.0f} s" if seconds < 120 else f"{seconds / 60:.0f} min"


def start_ray(ray: Any, address: str | None, cpus: int | None) -> None:
    """``ray.init`` without the dashboard and without the workers' output on our terminal
    (each trial writes its own run directory; failures come back as records)."""
    kwargs: dict[str, Any] = {
        "include_dashboard": False,
        "log_to_driver": False,
        "logging_level": logging.ERROR,
        "configure_logging": True,
    }
    if address is None:
        kwargs["num_cpus"] = cpus
    try:
        ray.init(address=address, **kwargs)
    except (ConnectionError, ValueError, RuntimeError) as exc:
        where = f"the Ray cluster at {address!r}" if address else "a local Ray"
        raise SweepError(f"cannot start {where}: {' '.join(str(exc).split())}") from None


def run_sweep(
    trials: Sequence[Trial],
    out: str | Path,
    *,
    address: str | None = None,
    cpus: int | None = None,
    resume: bool = False,
    stream: TextIO | None = sys.stderr,
    reuse_workers: bool = True,
) -> dict[str, dict[str, Any]]:
    """Run the trials not yet finished in ``out`` as Ray Tune trials (1 CPU each) and
    write results.csv, summary.md and pareto.png; returns the records by trial name.

    When Ray is already initialised (a test's session, a notebook) it is used as is and
    left running; otherwise it is started (``address``: an existing cluster's, else a
    local Ray with ``cpus`` CPUs, default all) and shut down at the end.
    ``reuse_workers``: a worker process runs trial after trial (Tune's ``reuse_actors``),
    so torch, stable-baselines3 and the simulators are imported once per worker instead of
    once per trial (bench/sweep_overhead.py measures both).
    """
    ray, tune = import_ray()
    out = Path(out).resolve()
    todo = prepare(out, trials, resume)
    reporter = Reporter(out, trials, todo, stream)
    if stream is not None and resume:
        stream.write(
            f"resuming {out}: {len(trials) - len(todo)} of {len(trials)} trials "
            f"finished before, {len(todo)} to run\n"
        )
    if todo:
        started = not ray.is_initialized()
        if started:
            start_ray(ray, address, cpus)
        try:
            _fit(ray, tune, out, todo, reporter, stream, reuse_workers)
        finally:
            if started:
                ray.shutdown()
    found = records(out, trials)
    write_outputs(out, trials, found)
    return found


def _fit(
    ray: Any,
    tune: Any,
    out: Path,
    todo: Sequence[Trial],
    reporter: Reporter,
    stream: TextIO | None,
    reuse_workers: bool,
) -> None:
    class Progress(tune.Callback):
        def on_trial_complete(
            self, iteration: int, trials: list[Any], trial: Any, **info: Any
        ) -> None:
            reporter.finished(trial.config["trial"]["name"])

        def on_trial_error(
            self, iteration: int, trials: list[Any], trial: Any, **info: Any
        ) -> None:
            reporter.finished(trial.config["trial"]["name"], _error_text(trial))

    if stream is not None:
        cpus = int(ray.cluster_resources().get("CPU", 0))
        plural = "" if cpus == 1 else "s"
        stream.write(
            f"sweep: {len(todo)} trials on Ray ({cpus} CPU{plural}, 1 per trial); run "
            f"directories under {out / 'runs'}\n"
        )
        stream.flush()
    logging.getLogger("ray").setLevel(logging.ERROR)  # e.g. Tune's notes on missing logs
    name = f"tune-{time.strftime('%Y%m%d-%H%M%S')}"
    tuner = tune.Tuner(
        tune.with_resources(_entry(), {"cpu": 1}),
        param_space={
            "trial": tune.grid_search([t.as_dict() for t in todo]),
            "out": str(out),
            "cwd": os.getcwd(),
        },
        tune_config=tune.TuneConfig(
            trial_name_creator=_trial_name,
            trial_dirname_creator=_trial_name,
            reuse_actors=reuse_workers,
        ),
        run_config=tune.RunConfig(
            storage_path=str(out / "ray"),
            name=name,
            verbose=0,
            callbacks=[Progress()],
            failure_config=tune.FailureConfig(max_failures=0),
        ),
    )
    grid = tuner.fit()
    for result in grid:  # trials whose error no callback saw (the callback is best effort)
        if result.error is not None and result.config:
            reporter.finished(
                result.config["trial"]["name"], f"{type(result.error).__name__}: {result.error}"
            )
    for trial in todo:  # Tune stopped early (interrupted): what never ran stays unrecorded
        if read_record(out, trial) is None and trial.name not in reporter.seen and stream:
            stream.write(printable(f"not run: {trial.label}\n"))


def _entry() -> Any:
    from .trial import tune_entry

    return tune_entry


def _trial_name(trial: Any) -> str:
    return str(trial.config["trial"]["name"])


def _error_text(trial: Any) -> str:
    """The first line of the error Ray recorded for ``trial`` (a worker that died)."""
    path = getattr(trial, "error_file", None)
    try:
        text = Path(path).read_text() if path else ""
    except OSError:
        text = ""
    lines = [line for line in text.splitlines() if line.strip()]
    return lines[-1][:300] if lines else "the trial's Ray worker failed"
