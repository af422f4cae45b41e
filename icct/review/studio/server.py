"""The studio's web app (Starlette) and its server (uvicorn on 127.0.0.1 only).

Security, as a local notebook server does it: the server binds the loopback address only;
a random token is printed with the address, and every request without it (query
``token=...`` or header ``Authorization: Bearer ...``) gets 403, as does a request whose
Host is not the loopback address (DNS rebinding); request bodies are capped; the page runs
under a Content-Security-Policy that allows only its own nonce-tagged script and style and
requests to this server. The JSON API (README "Review studio") is what the page uses.
"""

from __future__ import annotations

import hmac
import json
import secrets
import socket
import sys
import threading
import webbrowser
from importlib import resources
from typing import Any
from urllib.parse import parse_qs

from starlette.applications import Starlette
from starlette.requests import Request
from starlette.responses import HTMLResponse, JSONResponse, Response
from starlette.routing import Route
from starlette.types import ASGIApp, Receive, Scope, Send

from .session import Session, StudioError

MAX_BODY = 4 * 1024 * 1024  # bytes: far above any hand-edited tree, far below harm
HOST = "127.0.0.1"
_HEADERS = {
    "X-Content-Type-Options": "nosniff",
    "Referrer-Policy": "no-referrer",
    "Cache-Control": "no-store",
    "X-Frame-Options": "DENY",
}


def _error(status: int, message: str) -> JSONResponse:
    return JSONResponse({"error": message}, status_code=status, headers=_HEADERS)


class Guard:
    """ASGI middleware: the token, the Host header and the body size, before any route."""

    def __init__(self, app: ASGIApp, token: str, hosts: frozenset[str]) -> None:
        self.app, self.token, self.hosts = app, token, hosts

    def _allowed(self, scope: Scope) -> str | None:
        headers = {
            k.decode("latin-1").lower(): v.decode("latin-1") for k, v in scope.get("headers", [])
        }
        if _hostname(headers.get("host", "")) not in self.hosts:
            return "forbidden: the studio answers only on the loopback address"
        given = parse_qs(scope.get("query_string", b"").decode("latin-1")).get("token", [])
        auth = headers.get("authorization", "")
        if auth[:7].lower() == "bearer ":
            given.append(auth[7:].strip())
        if not any(hmac.compare_digest(g.encode(), self.token.encode()) for g in given):
            return "forbidden: missing or wrong token (use the address the studio printed)"
        length = headers.get("content-length")
        if length is not None and (not length.isdigit() or int(length) > MAX_BODY):
            return "too large"
        return None

    async def __call__(self, scope: Scope, receive: Receive, send: Send) -> None:
        if scope["type"] == "websocket":  # the studio has none: refuse before any route
            await send({"type": "websocket.close", "code": 1008})
            return
        if scope["type"] != "http":
            await self.app(scope, receive, send)
            return
        why = self._allowed(scope)
        if why == "too large":
            await _error(413, f"request body over {MAX_BODY} bytes")(scope, receive, send)
        elif why is not None:
            await _error(403, why)(scope, receive, send)
        else:
            await self.app(scope, receive, send)


def _hostname(host: str) -> str:
    """``127.0.0.1:8000`` -> ``127.0.0.1``; ``[::1]:8000`` -> ``[::1]``."""
    if host.startswith("["):
        return host[: host.find("]") + 1]
    return host.rsplit(":", 1)[0]


async def _body(request: Request) -> bytes:
    """The request body, refused past MAX_BODY even without a Content-Length."""
    chunks, size = [], 0
    async for chunk in request.stream():
        size += len(chunk)
        if size > MAX_BODY:
            raise StudioError(413, f"request body over {MAX_BODY} bytes")
        chunks.append(chunk)
    return b"".join(chunks)


def _page_template() -> str:
    """The page with its CSS and JS inlined (read once, from the package itself)."""
    static = resources.files(__package__) / "static"
    page = (static / "page.html").read_text(encoding="utf-8")
    return page.replace("{{CSS}}", (static / "studio.css").read_text(encoding="utf-8")).replace(
        "{{JS}}", (static / "studio.js").read_text(encoding="utf-8")
    )


def create_app(
    session: Session, token: str, hosts: frozenset[str] = frozenset({HOST, "localhost"})
) -> ASGIApp:
    """The studio as an ASGI app answering only requests that carry ``token``."""

    template = _page_template()

    def json_response(value: Any) -> Response:
        text = json.dumps(value, ensure_ascii=False, allow_nan=False)
        return Response(text, media_type="application/json", headers=_HEADERS)

    async def page(request: Request) -> Response:
        nonce = secrets.token_urlsafe(16)
        csp = (
            f"default-src 'none'; script-src 'nonce-{nonce}'; style-src 'nonce-{nonce}'; "
            "img-src 'self' data:; connect-src 'self'; base-uri 'none'; "
            "form-action 'none'; frame-ancestors 'none'"
        )
        return HTMLResponse(
            template.replace("{{NONCE}}", nonce),
            headers={**_HEADERS, "Content-Security-Policy": csp},
        )

    async def get_policy(request: Request) -> Response:
        return json_response(session.policy_document())

    async def post_policy(request: Request) -> Response:
        body = await _body(request)
        return json_response(await _run(session.submit, body))

    async def state(request: Request) -> Response:
        return json_response(await _run(session.view))

    async def undo(request: Request) -> Response:
        return json_response(await _run(session.undo))

    async def redo(request: Request) -> Response:
        return json_response(await _run(session.redo))

    async def save(request: Request) -> Response:
        await _body(request)
        return json_response(await _run(session.save))

    async def report(request: Request) -> Response:
        html = await _run(session.report)
        return HTMLResponse(
            html,
            headers={
                **_HEADERS,
                "Content-Security-Policy": "default-src 'none'; style-src 'unsafe-inline'; "
                "img-src data:",
            },
        )

    async def plot(request: Request) -> Response:
        q = request.query_params
        data = await _run(session.plot, q.get("x"), q.get("y"), q.get("output"))
        return Response(data, media_type="image/png", headers=_HEADERS)

    async def rollout(request: Request) -> Response:
        body = await _body(request)
        try:
            doc = json.loads(body or b"{}")
            episodes = doc.get("episodes", 5) if isinstance(doc, dict) else None
        except (json.JSONDecodeError, UnicodeDecodeError):
            episodes = None
        if isinstance(episodes, bool) or not isinstance(episodes, int):
            raise StudioError(422, 'expected {"episodes": N}')
        return json_response(await _run(session.rollout, episodes))

    async def studio_error(request: Request, exc: Exception) -> Response:
        assert isinstance(exc, StudioError)
        return _error(exc.status, exc.message)

    async def not_found(request: Request, exc: Exception) -> Response:
        return _error(getattr(exc, "status_code", 404), "no such page")

    routes = [
        Route("/", page),
        Route("/api/policy", get_policy, methods=["GET"]),
        Route("/api/policy", post_policy, methods=["POST"]),
        Route("/api/state", state, methods=["GET"]),
        Route("/api/undo", undo, methods=["POST"]),
        Route("/api/redo", redo, methods=["POST"]),
        Route("/api/save", save, methods=["POST"]),
        Route("/api/report", report, methods=["GET"]),
        Route("/api/plot", plot, methods=["GET"]),
        Route("/api/rollout", rollout, methods=["POST"]),
    ]
    app = Starlette(
        routes=routes,
        exception_handlers={StudioError: studio_error, 404: not_found, 405: not_found},
    )
    return Guard(app, token, hosts)


async def _run(fn: Any, *args: Any) -> Any:
    """A blocking session call in a worker thread (verification is CPU work)."""
    from starlette.concurrency import run_in_threadpool

    return await run_in_threadpool(fn, *args)


def serve(session: Session, port: int = 0, open_browser: bool = True) -> int:
    """Serve the studio on 127.0.0.1:``port`` (0: a free port) until Ctrl-C; print the
    address with its token first."""
    import uvicorn

    from ...cli.common import UsageError

    sock = socket.socket(socket.AF_INET, socket.SOCK_STREAM)
    sock.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
    try:
        sock.bind((HOST, port))
    except OSError as exc:
        sock.close()
        raise UsageError(f"cannot listen on {HOST}:{port}: {exc.strerror or exc}") from None
    sock.listen(64)
    real_port = sock.getsockname()[1]
    token = secrets.token_urlsafe(32)
    url = f"http://{HOST}:{real_port}/?token={token}"
    print(f"icct studio: {url}", flush=True)
    print(
        f"editing {session.source or 'the policy'}; Save writes {session.save_path}; Ctrl-C stops",
        file=sys.stderr,
        flush=True,
    )
    config = uvicorn.Config(
        create_app(session, token),
        log_level="warning",
        lifespan="off",
        access_log=False,
        server_header=False,
    )
    server = uvicorn.Server(config)
    if open_browser:
        threading.Timer(0.5, webbrowser.open, args=(url,)).start()
    try:
        server.run(sockets=[sock])
    except KeyboardInterrupt:  # uvicorn re-raises Ctrl-C after its graceful shutdown
        pass
    finally:
        sock.close()
    print("icct studio: stopped", file=sys.stderr)
    return 0
