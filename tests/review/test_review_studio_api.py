"""The studio's JSON API, driven with an HTTP client: the token, refused IRs that change
nothing, re-verification after an edit, undo/redo, and saving with provenance."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import pytest
from starlette.testclient import TestClient

from icct.ir import digest, dump, load, loads
from icct.review.studio.server import MAX_BODY, create_app
from icct.review.studio.session import Session
from tests.support.review_helpers import STEP_PROPS, step_policy

TOKEN = "t0ken-for-tests"
BASE = "http://127.0.0.1:8123"
ROUTES = [
    ("GET", "/"),
    ("GET", "/api/policy"),
    ("POST", "/api/policy"),
    ("GET", "/api/state"),
    ("POST", "/api/undo"),
    ("POST", "/api/redo"),
    ("POST", "/api/save"),
    ("GET", "/api/report"),
    ("GET", "/api/plot"),
    ("POST", "/api/rollout"),
    ("GET", "/no/such/page"),
]


@pytest.fixture
def studio(tmp_path: Path) -> tuple[TestClient, Session, Path]:
    source = tmp_path / "step.json"
    dump(step_policy(), source)
    session = Session(
        load(source),
        props_text=STEP_PROPS,
        props_source="step.props.toml",
        save_path=tmp_path / "saved.json",
        source=str(source),
    )
    client = TestClient(
        create_app(session, TOKEN), base_url=BASE, headers={"Authorization": f"Bearer {TOKEN}"}
    )
    return client, session, tmp_path


def _edited(client: TestClient, threshold: float) -> dict[str, Any]:
    doc = client.get("/api/policy").json()
    doc["nodes"][0]["split"]["threshold"] = threshold
    return doc


def _status(view: dict[str, Any], name: str) -> str:
    return next(p["status"] for p in view["properties"] if p["name"] == name)


@pytest.mark.parametrize(("method", "path"), ROUTES)
def test_every_request_without_the_token_is_refused(studio: Any, method: str, path: str) -> None:
    client, _, _ = studio
    bare = TestClient(client.app, base_url=BASE)
    for headers, query in (
        ({}, ""),
        ({"Authorization": "Bearer wrong"}, ""),
        ({}, "?token=wrong"),
        ({"Authorization": f"Basic {TOKEN}"}, ""),
        ({}, f"?tok={TOKEN}"),
    ):
        r = bare.request(method, path + query, headers=headers)
        assert r.status_code == 403, (headers, query)
        assert r.json()["error"].startswith("forbidden")
    # the right token, as a query parameter or a bearer header, gets past the guard
    assert bare.request(method, f"{path}?token={TOKEN}").status_code != 403
    assert (
        bare.request(method, path, headers={"Authorization": f"Bearer {TOKEN}"}).status_code != 403
    )


def test_another_host_name_is_refused_even_with_the_token(studio: Any) -> None:
    client, _, _ = studio
    r = client.get("/api/policy", headers={"Host": "attacker.example:8123"})
    assert r.status_code == 403 and "loopback" in r.json()["error"]


@pytest.mark.parametrize(
    "body",
    [
        b"{not json",
        b'{"format": "icct.tree"}',
        json.dumps({"x": 1}).encode(),
        b"NaN",
    ],
)
def test_a_broken_ir_is_422_and_changes_nothing(studio: Any, body: bytes) -> None:
    client, _, _ = studio
    before = client.get("/api/policy").json()
    state = client.get("/api/state").json()
    r = client.post("/api/policy", content=body, headers={"Content-Type": "application/json"})
    assert r.status_code == 422 and r.json()["error"].startswith("invalid policy")
    assert client.get("/api/policy").json() == before
    after = client.get("/api/state").json()
    assert after["sha256"] == state["sha256"] and not after["can_undo"]


def test_semantically_broken_trees_are_422(studio: Any) -> None:
    client, _, _ = studio
    before = client.get("/api/policy").json()
    for break_it in (
        lambda d: d["nodes"][0].update(true=0),  # a cycle
        lambda d: d["nodes"][0]["split"].update(threshold="5"),
        lambda d: d["nodes"][0]["split"].update(op="=="),
        lambda d: d["nodes"][1]["leaf"].update(values=[1.0, 2.0]),
        lambda d: d["inputs"][0].update(name="renamed"),
    ):  # props no longer fit
        doc = json.loads(json.dumps(before))
        break_it(doc)
        r = client.post("/api/policy", json=doc)
        assert r.status_code == 422, doc
        assert isinstance(r.json()["error"], str) and r.json()["error"]
        assert client.get("/api/policy").json() == before


def test_an_edit_turns_a_violation_into_a_proof(studio: Any) -> None:
    client, _, _ = studio
    first = client.get("/api/state").json()
    assert _status(first, "small when x <= 6") == "violated"
    cex = next(p for p in first["properties"] if p["status"] == "violated")["counterexample"]
    assert 5.0 < cex["x"] <= 6.0
    r = client.post("/api/policy", json=_edited(client, 6.0))
    assert r.status_code == 200
    view = r.json()
    assert set(view) >= {"sha256", "properties", "bounds"}
    assert {"name", "status", "method", "counterexample"} <= set(view["properties"][0])
    assert _status(view, "small when x <= 6") == "proved"
    assert _status(view, "u within [0, 10]") == "proved"
    assert view["sha256"] == digest(loads(json.dumps(client.get("/api/policy").json())))
    assert view["sha256"] != first["sha256"]
    assert view["changes"]["verdicts"] == [
        {"name": "small when x <= 6", "before": "violated", "after": "proved"}
    ]
    tree = view["changes"]["tree"]
    assert [c["kind"] for c in tree["changes"]] == ["split"]
    assert tree["changes"][0]["before"]["threshold"] == 5.0
    assert tree["changes"][0]["after"]["threshold"] == 6.0
    assert tree["leaves_touched"] == [1, 2]  # both regions moved
    assert view["can_undo"] and not view["can_redo"]
    assert view["bounds"]["u"]["min"] == 0.0 and view["bounds"]["u"]["max"] == 10.0


def test_the_same_policy_again_is_not_an_edit(studio: Any) -> None:
    client, _, _ = studio
    r = client.post("/api/policy", json=client.get("/api/policy").json())
    assert r.status_code == 200 and not r.json()["can_undo"] and r.json()["edits"] == []


def test_undo_and_redo(studio: Any) -> None:
    client, _, _ = studio
    s0 = client.get("/api/state").json()["sha256"]
    s1 = client.post("/api/policy", json=_edited(client, 6.0)).json()["sha256"]
    s2 = client.post("/api/policy", json=_edited(client, 7.5)).json()["sha256"]
    assert client.post("/api/undo").json()["sha256"] == s1
    assert client.get("/api/policy").json()["nodes"][0]["split"]["threshold"] == 6.0
    assert client.post("/api/undo").json()["sha256"] == s0
    assert client.post("/api/undo").status_code == 409
    assert client.post("/api/redo").json()["sha256"] == s1
    # a new edit after an undo drops what could have been redone
    view = client.post("/api/policy", json=_edited(client, 8.0)).json()
    assert not view["can_redo"] and view["sha256"] not in (s0, s1, s2)
    assert [e["after"]["threshold"] for e in view["edits"]] == [6.0, 8.0]


def test_save_writes_the_edit_with_its_provenance(studio: Any) -> None:
    client, _, tmp_path = studio
    original = load(tmp_path / "step.json")
    client.post("/api/policy", json=_edited(client, 6.0))
    doc = client.get("/api/policy").json()
    doc["nodes"][2]["leaf"]["values"] = [9.5]
    client.post("/api/policy", json=doc)
    # a path in the body is ignored: the target is fixed when the studio starts
    r = client.post("/api/save", json={"path": str(tmp_path / "elsewhere.json")})
    assert r.status_code == 200
    assert not (tmp_path / "elsewhere.json").exists()
    saved = load(tmp_path / "saved.json")
    assert r.json()["path"] == str(tmp_path / "saved.json")
    assert r.json()["sha256"] == digest(saved)
    assert saved.metadata["edited_from"] == digest(original)
    edits = saved.metadata["edits"]
    assert [(e["edit"], e["kind"], e["node"]) for e in edits] == [(1, "split", 0), (2, "leaf", 2)]
    assert edits[0]["before"]["threshold"] == 5.0 and edits[0]["after"]["threshold"] == 6.0
    assert edits[1]["before"]["values"] == (10.0,) and edits[1]["after"]["values"] == (9.5,)
    assert saved.nodes == loads(json.dumps(doc)).nodes
    assert load(tmp_path / "step.json") == original  # the opened file is untouched
    assert not [p for p in tmp_path.iterdir() if p.name.startswith(".saved")]  # no temp left


def test_pruning_a_subtree_is_reported_by_path(tmp_path: Path) -> None:
    from icct.ir import Policy
    from icct.review.edits import diff

    p = load("examples/inverted_pendulum.json")
    nodes = list(p.nodes)
    # replace the subtree at node 4 (leaves 5, 6) by a copy of leaf 5
    pruned = Policy(
        name=p.name,
        inputs=p.inputs,
        outputs=p.outputs,
        description=p.description,
        nodes=(
            nodes[0].__class__(nodes[0].feature, nodes[0].op, nodes[0].threshold, 1, 4),
            *nodes[1:4],
            nodes[5],
        ),
    )
    d = diff(p, pruned).to_json()
    assert [(c["kind"], c["node"], c["path"]) for c in d["changes"]] == [("pruned", 4, "root/no")]
    assert d["changes"][0]["before"] == {"leaves": [5, 6]}
    assert d["leaves_touched"] == [4]
    assert diff(p, p).to_json() == {"changes": [], "leaves_touched": []}


def test_bodies_are_size_limited(studio: Any) -> None:
    client, _, _ = studio
    big = b"x" * (MAX_BODY + 1)
    r = client.post("/api/policy", content=big)
    assert r.status_code == 413

    def chunks() -> Any:  # no Content-Length: the limit holds while reading
        for _ in range(MAX_BODY // 65536 + 2):
            yield b" " * 65536

    r = client.post("/api/policy", content=chunks())
    assert r.status_code == 413


def test_plot_report_and_rollout_without_env(studio: Any) -> None:
    client, _, _ = studio
    r = client.get("/api/plot", params={"x": "x", "y": "y", "output": "u"})
    assert r.status_code == 200 and r.content[:4] == b"\x89PNG"
    assert client.get("/api/plot", params={"x": "../../etc/passwd", "y": "y"}).status_code == 422
    sha = client.post("/api/policy", json=_edited(client, 6.0)).json()["sha256"]
    report = client.get("/api/report")
    assert report.status_code == 200 and sha in report.text
    assert "default-src 'none'" in report.headers["content-security-policy"]
    assert client.post("/api/rollout", json={"episodes": 1}).status_code == 409


def test_the_page_runs_under_a_strict_content_security_policy(studio: Any) -> None:
    client, _, _ = studio
    r = client.get("/")
    csp = r.headers["content-security-policy"]
    nonce = csp.split("'nonce-", 1)[1].split("'", 1)[0]
    assert "unsafe-inline" not in csp and "unsafe-eval" not in csp
    assert r.text.count(f'nonce="{nonce}"') == 2  # the one style and the one script
    assert "{{" not in r.text
    assert client.get("/").headers["content-security-policy"] != csp  # a nonce per page


@pytest.mark.parametrize(
    ("argv", "message"),
    [
        (["--properties", "no/such.toml"], "cannot read property file"),
        (["--env", "NoSuchEnv-v9"], "NoSuchEnv-v9"),
        (["--port", "70000"], "0..65535"),
    ],
)
def test_studio_bad_input_exits_2_before_serving(
    argv: list[str], message: str, capsys: pytest.CaptureFixture[str]
) -> None:
    from icct.cli import main

    assert main(["studio", "examples/inverted_pendulum.json", "--no-browser", *argv]) == 2
    captured = capsys.readouterr()
    assert captured.err.startswith("icct: error:") and message in captured.err
    assert captured.err.count("\n") == 1 and "icct studio: http" not in captured.out


def test_studio_refuses_a_port_in_use(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    import socket

    from icct.cli import main

    with socket.socket() as taken:
        taken.bind(("127.0.0.1", 0))
        taken.listen(1)
        port = taken.getsockname()[1]
        assert (
            main(
                [
                    "studio",
                    "examples/inverted_pendulum.json",
                    "--no-browser",
                    "--port",
                    str(port),
                    "-o",
                    str(tmp_path / "s.json"),
                ]
            )
            == 2
        )
    assert f"cannot listen on 127.0.0.1:{port}" in capsys.readouterr().err


def test_rollout_of_the_working_policy(tmp_path: Path) -> None:
    policy = load("examples/inverted_pendulum.json")
    session = Session(policy, save_path=tmp_path / "s.json", env_id="icct/InvertedPendulum-v5")
    client = TestClient(
        create_app(session, TOKEN), base_url=BASE, headers={"Authorization": f"Bearer {TOKEN}"}
    )
    assert client.post("/api/rollout", json={"episodes": 0}).status_code == 422
    assert client.post("/api/rollout", json={"episodes": "2"}).status_code == 422
    r = client.post("/api/rollout", json={"episodes": 2})
    assert r.status_code == 200
    doc = r.json()
    assert doc["episodes"] == 2 and len(doc["returns"]) == 2
    assert sum(doc["leaf_visits"].values()) == doc["steps"]
    assert 0.0 <= doc["share_inside_domain"] <= 1.0
    assert doc["plot"].startswith("data:image/png;base64,")
    report = client.get("/api/report").text
    assert "Rollouts in icct/InvertedPendulum-v5" in report


def test_websockets_are_refused(studio: Any) -> None:
    client, _, _ = studio
    with pytest.raises(Exception), client.websocket_connect(f"/?token={TOKEN}"):  # noqa: B017
        pass
