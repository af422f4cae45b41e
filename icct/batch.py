"""Batch evaluation through CSV files: one input per row, columns named like the inputs."""

from __future__ import annotations

import csv
import io
import math
import os

import numpy as np

from .files import read_bytes
from .ir import IRError, Policy, evaluate, in_domain, leaf_index
from .specs import parse_number


def read_inputs(policy: Policy, path: str | os.PathLike[str]) -> np.ndarray:
    """(rows, n) float64 inputs from a CSV file with a header of input names (any order).

    Every input needs a column and every column must name an input; cells are numbers
    (``nan`` and ``inf`` allowed: such rows are out of domain). A UTF-8 byte-order mark
    and blank lines are ignored.
    """
    source = os.fspath(path)
    try:
        text = read_bytes(source).decode("utf-8-sig")
        reader = csv.reader(io.StringIO(text, newline=""))
        rows = [(reader.line_num, row) for row in reader if row]  # skip blank lines
    except OSError as exc:
        raise IRError(f"cannot read input file {source!r}: {exc.strerror}") from None
    except UnicodeDecodeError as exc:
        raise IRError(f"{source}: not UTF-8 text ({exc.reason} at byte {exc.start})") from None
    except csv.Error as exc:
        raise IRError(f"{source}: not a readable CSV file: {exc}") from None
    if not rows:
        raise IRError(f"{source}: empty file (expected a header of input names)")
    header = [h.strip() for h in rows[0][1]]
    unknown = [h for h in header if h not in policy.input_names]
    if unknown:
        raise IRError(
            f"{source}: unknown input column {unknown[0]!r}; inputs are: "
            f"{', '.join(policy.input_names)}"
        )
    if len(set(header)) != len(header):
        raise IRError(f"{source}: a column name appears twice in the header")
    missing = [n for n in policy.input_names if n not in header]
    if missing:
        raise IRError(f"{source}: missing columns for inputs: {', '.join(missing)}")
    order = [header.index(n) for n in policy.input_names]
    X = np.empty((len(rows) - 1, len(order)))
    for k, (line, row) in enumerate(rows[1:]):
        if len(row) != len(header):
            raise IRError(f"{source}: line {line} has {len(row)} cells, the header {len(header)}")
        for i, c in enumerate(order):
            X[k, i] = parse_number(row[c].strip(), f"{source}: line {line}, column {header[c]!r}")
    return X


def results_csv(policy: Policy, X: np.ndarray) -> str:
    """CSV text: the inputs, then the deployed outputs (or action), leaf id and in_domain."""
    leaves = leaf_index(policy, X)
    inside = in_domain(policy, X)
    result = evaluate(policy, X)
    out = io.StringIO()
    writer = csv.writer(out, lineterminator="\n")
    results = ["action"] if policy.is_discrete else list(policy.output_names)
    header = [*policy.input_names, *results, "leaf", "in_domain"]
    if len(set(header)) != len(header):
        raise IRError(
            "cannot write the results as CSV: an input or output is named like "
            "one of the result columns action, leaf, in_domain"
        )
    writer.writerow(header)
    for k in range(X.shape[0]):
        values = (
            [policy.actions[result[k]]]
            if policy.actions is not None
            else [_number(v) for v in result[k]]
        )
        flag = "true" if inside[k] else "false"
        writer.writerow([*map(_number, X[k]), *values, int(leaves[k]), flag])
    return out.getvalue()


def _number(x: float) -> str:
    return repr(float(x)) if math.isfinite(x) else str(float(x))
