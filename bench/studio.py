"""Re-verification after an edit in the review studio, on the shipped examples.

For each examples/*.json, an edit (the root split's threshold moved, alternating between
two values so every request is a real change) is POSTed to the studio's API
(``POST /api/policy`` through Starlette's test client: parse, validate, every property,
exact bounds, switching, the diff against the original, the tree picture, the JSON
answer). The pendulum uses examples/inverted_pendulum.props.toml; the other two examples
have no property file, so this script gives each a small one (PROPS below). Columns:

- ``edit_ms``: median milliseconds of one edit's round trip (the requirement: <= 1000).
- ``max_ms``: the slowest of the runs.
- ``plot_ms``: median of the output map's redraw (``GET /api/plot``), which the page
  loads after the answer.
- ``cli_ms``: the baseline, what a reviewer did before the studio: a fresh
  ``icct verify`` (or ``icct bounds`` without properties) process on the edited file.
- ``ratio``: cli_ms / edit_ms.

Run from the repository root (one run at a time; about a minute)::

    .venv/bin/python bench/studio.py        # table + bench/results/studio.json
"""

from __future__ import annotations

import json
import os
import platform
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))  # icct, verify, export

from starlette.testclient import TestClient

from icct.ir import Split, dump, load, loads
from icct.review.studio.server import create_app
from icct.review.studio.session import Session

ROOT = Path(__file__).resolve().parent.parent
RUNS = 15
TOKEN = "bench"
PROPS = {
    "inverted_pendulum": (ROOT / "examples/inverted_pendulum.props.toml").read_text(),
    "lane_change": """
[[property]]
name = "no lane change when the gap ahead is large"
assume = "headway >= 50"
guarantee = 'action != "change_left"'

[[property]]
name = "slow down when close and the left lane is blocked"
assume = "headway <= 5 and left_gap <= 10"
guarantee = 'action == "slow_down"'
""",
    "car_following": """
[[property]]
name = "acceleration within limits"
guarantee = "-3 <= accel <= 2"

[[property]]
name = "brakes when close and closing"
assume = "gap <= 10 and relative_speed <= -2"
guarantee = "accel <= 0"
""",
}


def _cli(args: list[str]) -> float:
    start = time.perf_counter()
    subprocess.run(
        [sys.executable, "-c", "import sys; from icct.cli import main; sys.exit(main())", *args],
        cwd=ROOT,
        capture_output=True,
        env={**os.environ, "PYTHONPATH": str(ROOT)},
        check=False,
    )
    return time.perf_counter() - start


def measure(path: Path) -> dict[str, object]:
    policy = load(path)
    props = PROPS.get(policy.name)
    root = policy.nodes[0]
    assert isinstance(root, Split)
    with tempfile.TemporaryDirectory() as tmp:
        session = Session(
            policy,
            props_text=props,
            props_source=f"{policy.name}.props.toml",
            save_path=Path(tmp) / "saved.json",
            source=str(path),
        )
        client = TestClient(
            create_app(session, TOKEN),
            base_url="http://127.0.0.1",
            headers={"Authorization": f"Bearer {TOKEN}"},
        )
        base = client.get("/api/policy").json()
        low, high = root.threshold, root.threshold + 0.5 * (abs(root.threshold) + 1)
        edits, plots = [], []
        for k in range(RUNS):
            doc = json.loads(json.dumps(base))
            doc["nodes"][0]["split"]["threshold"] = high if k % 2 == 0 else low + 1e-3 * k
            start = time.perf_counter()
            r = client.post("/api/policy", json=doc)
            edits.append(time.perf_counter() - start)
            assert r.status_code == 200, r.text
            start = time.perf_counter()
            assert client.get("/api/plot").status_code == 200
            plots.append(time.perf_counter() - start)
        edited = Path(tmp) / "edited.json"
        dump(loads(json.dumps(doc)), edited)
        if props is not None:
            props_file = Path(tmp) / "p.toml"
            props_file.write_text(props)
            cli = [_cli(["verify", str(edited), str(props_file), "--json", "-"]) for _ in range(3)]
        else:
            cli = [_cli(["bounds", str(edited)]) for _ in range(3)]
        statuses = [p["status"] for p in r.json()["properties"]]
    edit_ms = statistics.median(edits) * 1000
    cli_ms = statistics.median(cli) * 1000
    return {
        "example": path.name,
        "nodes": len(policy.nodes),
        "properties": len(statuses),
        "statuses": statuses,
        "edit_ms": edit_ms,
        "max_ms": max(edits) * 1000,
        "plot_ms": statistics.median(plots) * 1000,
        "cli_ms": cli_ms,
        "ratio": cli_ms / edit_ms,
        "runs": RUNS,
    }


def main() -> None:
    rows = [measure(p) for p in sorted((ROOT / "examples").glob("*.json"))]
    head = (
        f"{'example':<24} {'nodes':>5} {'props':>5} {'edit_ms':>8} {'max_ms':>8} "
        f"{'plot_ms':>8} {'cli_ms':>8} {'ratio':>6}"
    )
    print(head)
    for r in rows:
        print(
            f"{r['example']:<24} {r['nodes']:>5} {r['properties']:>5} {r['edit_ms']:>8.1f} "
            f"{r['max_ms']:>8.1f} {r['plot_ms']:>8.1f} {r['cli_ms']:>8.1f} "
            f"{r['ratio']:>6.1f}"
        )
    worst = max(r["max_ms"] for r in rows)  # type: ignore[type-var]
    print(f"slowest edit: {worst:.1f} ms (requirement: <= 1000 ms)")
    out = ROOT / "bench/results/studio.json"
    out.parent.mkdir(parents=True, exist_ok=True)
    out.write_text(
        json.dumps(
            {
                "machine": {"python": platform.python_version(), "cpus": os.cpu_count()},
                "runs": RUNS,
                "results": rows,
            },
            indent=2,
        )
        + "\n"
    )
    print(f"wrote {out.relative_to(ROOT)}")


if __name__ == "__main__":
    main()
