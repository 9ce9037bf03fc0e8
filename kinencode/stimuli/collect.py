"""``kinencode collect``: serve a stimulus set's experiment to observers' browsers and store each answer as it comes.

A Starlette app (served by uvicorn) over :class:`~kinencode.stimuli.store.AnswerStore`:

- ``GET /experiment/`` the set's ``experiment/index.html``; ``GET /experiment/collect.js`` tells the page where to
  send answers (from disk the page has no such file and saves a CSV instead); the jsPsych files and the videos are
  served from a list made at start from the set's own files: nothing a browser sends becomes a path.
- ``POST /api/answers`` one answer, JSON ``{observer, stimulus, order_index, order_seed, encodes, rt, confidence}``:
  200 ``{"result": "stored" | "duplicate"}`` (a resent answer is stored once), 409 for a different answer to a
  stimulus already answered, 400 for a body that is not a JSON object, 413 for a body over :data:`MAX_BODY` bytes,
  422 for a bad field (an observer id not ``[A-Za-z0-9_-]{1,64}``, a stimulus not in the set's test, an
  ``order_index`` or ``order_seed`` that is not the stimulus's place in the observer's own order, …). A refused
  request stores nothing.
- ``GET /api/observers/<id>`` the order indices answered (the page resumes at the first one missing).
- ``GET /`` progress per observer (a page), ``GET /api/progress`` the same as JSON.

With a token, every request must carry it: ``?token=`` (the page's URL; the answer sets a cookie for the rest), the
cookie, or the ``X-Kinencode-Token`` header; else 401.
"""

from __future__ import annotations

import contextlib
import csv
import functools
import hmac
import html
import json
import math
import socket
import threading
from pathlib import Path
from typing import Any

from kinencode.errors import InputError
from kinencode.stimuli.orders import OBSERVER_ID, OrderDesign, observer_order, order_seed
from kinencode.stimuli.readout import read_set
from kinencode.stimuli.store import Answer, AnswerStore, Stored, set_sha256

__all__ = ["MAX_BODY", "Collector", "build_app", "listen"]

MAX_BODY = 64 * 1024
"""The largest request body accepted [bytes]."""

_COOKIE = "kinencode_token"


class _Study:
    """What the server knows of the set: test stimuli by (display, trial, version), the order design, the files."""

    def __init__(self, folder: Path) -> None:
        self.folder = folder
        self.stimuli, self.manifest = read_set(folder)
        counter = self.manifest.get("counterbalancing") or {}
        if "n_versions" not in counter:
            raise InputError(f"{folder}: a stimulus set of an older kinencode (no per-observer orders); export it "
                             "again")
        self.design = OrderDesign(counter["n_trials"], counter["n_versions"], counter["n_displays"], counter["seed"])
        self.by_index: dict[tuple[int, int, int], str] = {}
        with (folder / "conditions.csv").open(newline="") as fh:
            for row in csv.DictReader(fh):
                if row["phase"] == "test":
                    key = (int(row["display_index"]), int(row["trial_index"]), int(row["version_index"]))
                    self.by_index[key] = row["stimulus"]
        self.n_trials = len(self.by_index)
        if not self.manifest.get("experiment"):
            raise InputError(f"{folder}: the set has no browser experiment to serve; export it with a video and "
                             "without --no-experiment")
        config = self.manifest["experiment"].get("config") or {}
        self.confidence_levels = int(config.get("confidence_levels", 9))
        listed = ["experiment/index.html", *self.manifest.get("files", {})]
        self.files = {rel: folder / rel for rel in listed
                      if rel.startswith(("experiment/", "video/")) and (folder / rel).is_file()}
        # A cache of this study's own (a method's lru_cache would keep every study alive in a class-wide cache).
        self.places = functools.lru_cache(maxsize=4096)(self._places)

    def _places(self, observer: str) -> dict[str, int]:
        """stimulus → its order_index in the observer's order."""
        return {self.by_index[(p.display_index, p.trial_index, p.version_index)]: p.order_index
                for p in observer_order(self.design, observer)}


def _error(status: int, message: str):
    from starlette.responses import JSONResponse

    return JSONResponse({"error": message}, status_code=status)


def _int(v: Any) -> bool:
    return isinstance(v, int) and not isinstance(v, bool)


def _check(study: _Study, body: Any) -> Answer | str:
    """The answer in a request body, or what is wrong with it."""
    if not isinstance(body, dict):
        return "the body must be a JSON object"
    observer, stimulus = body.get("observer"), body.get("stimulus")
    if not isinstance(observer, str) or not OBSERVER_ID.fullmatch(observer):
        return "observer must be 1 to 64 of A-Z, a-z, 0-9, _ and -"
    if not isinstance(stimulus, str) or stimulus not in study.stimuli:
        return "stimulus is not in the stimulus set"
    if study.stimuli[stimulus].phase != "test":
        return "stimulus is a practice stimulus: practice answers are not stored"
    place = study.places(observer).get(stimulus)
    if not _int(body.get("order_index")) or body["order_index"] != place:
        return f"order_index must be {place}: the stimulus's place in this observer's order"
    seed = order_seed(study.design.seed, observer)
    if not _int(body.get("order_seed")) or body["order_seed"] != seed:
        return f"order_seed must be {seed} for this observer"
    if body.get("encodes") not in (0, 1) or isinstance(body.get("encodes"), bool):
        return "encodes must be 1 or 0"
    rt = body.get("rt")
    if rt is not None and (not isinstance(rt, (int, float)) or isinstance(rt, bool) or not math.isfinite(rt) or rt < 0):
        return "rt must be a time in ms (a number, not negative) or null"
    conf = body.get("confidence")
    if conf is not None and (not _int(conf) or not 1 <= conf <= study.confidence_levels):
        return f"confidence must be an integer 1 to {study.confidence_levels} or null"
    return Answer(observer, stimulus, body["order_index"], seed, int(body["encodes"]),
                  None if rt is None else float(rt), conf)


def build_app(folder: str | Path, db: str | Path, *, token: str | None = None):
    """The Starlette app serving the set in ``folder`` and storing answers in ``db`` (created when missing).

    Raises:
        InputError: the folder is not a stimulus set of this kinencode, or the database belongs to another set.
    """
    from starlette.applications import Starlette
    from starlette.concurrency import run_in_threadpool
    from starlette.middleware import Middleware
    from starlette.middleware.base import BaseHTTPMiddleware
    from starlette.requests import Request
    from starlette.responses import FileResponse, HTMLResponse, JSONResponse, RedirectResponse, Response
    from starlette.routing import Route

    folder = Path(folder)
    study = _Study(folder)
    store = AnswerStore(db, set_sha256(folder))

    async def answers(request: Request):
        body, refused = await _json_body(request)
        if refused is not None:
            return refused
        answer = _check(study, body)
        if isinstance(answer, str):
            return _error(422, answer)
        result = await run_in_threadpool(store.add, answer)
        if result is Stored.CONFLICT:
            return _error(409, "this observer already answered this stimulus differently; the first answer stays")
        return JSONResponse({"result": result.value})

    def observer(request: Request):
        oid = request.path_params["observer"]
        if not OBSERVER_ID.fullmatch(oid):
            return _error(422, "observer must be 1 to 64 of A-Z, a-z, 0-9, _ and -")
        return JSONResponse({"observer": oid, "answered": store.answered(oid), "n_trials": study.n_trials})

    def progress_rows() -> list[dict]:
        return [{**p, "n_trials": study.n_trials} for p in store.progress()]

    def progress(request: Request):
        return JSONResponse({"n_trials": study.n_trials, "observers": progress_rows()})

    def page(request: Request):
        return HTMLResponse(_progress_page(folder.name, progress_rows()))

    def collect_js(request: Request):
        cfg = {"answers": "../api/answers", "observers": "../api/observers/"}
        return Response(f"window.KINENCODE_COLLECT = {json.dumps(cfg)};\n", media_type="text/javascript")

    def experiment_dir(request: Request):
        return RedirectResponse(request.url.replace(path="/experiment/"))

    def static(request: Request):
        rel = request.path_params["path"]
        if rel == "experiment/":
            rel = "experiment/index.html"
        path = study.files.get(rel)  # a key into the set's own list; the request never names a file itself
        if path is None:
            return _error(404, "not found")
        return FileResponse(path)

    routes = [Route("/", page), Route("/api/progress", progress), Route("/api/answers", answers, methods=["POST"]),
              Route("/api/observers/{observer}", observer), Route("/experiment", experiment_dir),
              Route("/experiment/collect.js", collect_js), Route("/{path:path}", static)]
    @contextlib.asynccontextmanager
    async def lifespan(app):
        yield
        store.close()

    gated = [Middleware(BaseHTTPMiddleware, dispatch=_token_gate(token))] if token is not None else []
    app = Starlette(routes=routes, middleware=gated, lifespan=lifespan)
    app.state.store = store
    return app


async def _json_body(request) -> tuple[Any, Any]:
    """(the request's JSON body, None), read up to :data:`MAX_BODY` bytes, or (None, the error response saying why
    not: 413, 400)."""
    from starlette.requests import ClientDisconnect

    size = request.headers.get("content-length")
    if size is not None and (not size.isdigit() or int(size) > MAX_BODY):
        return None, _error(413, f"the body is over {MAX_BODY} bytes")
    chunks, total = [], 0
    try:
        async for chunk in request.stream():
            total += len(chunk)
            if total > MAX_BODY:
                return None, _error(413, f"the body is over {MAX_BODY} bytes")
            chunks.append(chunk)
    except ClientDisconnect:
        return None, _error(400, "the body was cut short")
    try:
        return json.loads(b"".join(chunks)), None
    except (ValueError, UnicodeDecodeError):
        return None, _error(400, "the body is not JSON")


def _progress_page(name: str, rows: list[dict]) -> str:
    """The progress page of set ``name``: one table row per observer (answered / trials, last answer)."""
    cells = "\n".join(f"<tr><td>{html.escape(p['observer'])}</td><td>{p['answered']} / {p['n_trials']}</td>"
                      f"<td>{html.escape(p['last_answer_at'] or '')}</td></tr>" for p in rows)
    return ('<!doctype html><html lang="en"><head><meta charset="utf-8"><meta http-equiv="refresh" content="5">'
            f"<title>kinencode collect</title></head><body><h1>kinencode collect: {html.escape(name)}</h1>"
            '<p>Observers open <a href="experiment/">experiment/</a>?observer=ID.</p>'
            "<table><tr><th>observer</th><th>answered</th><th>last answer (UTC)</th></tr>"
            f"{cells}</table></body></html>")


def _token_gate(token: str):
    """The middleware's dispatch: a request without ``token`` (query, cookie or header) is a 401; a request that
    gave it in the query gets it as a cookie."""

    async def gate(request, call_next):
        given = (request.query_params.get("token") or request.cookies.get(_COOKIE)
                 or request.headers.get("x-kinencode-token") or "")
        if not hmac.compare_digest(given.encode(), token.encode()):
            return _error(401, "a valid token is needed (?token=…)")
        response = await call_next(request)
        if request.query_params.get("token"):
            response.set_cookie(_COOKIE, token, httponly=True, samesite="strict")
        return response

    return gate


def listen(host: str, port: int) -> socket.socket:
    """A listening TCP socket on host:port (port 0: a free one), bound before the server runs, so that a client
    connecting right after this returns waits in the backlog instead of being refused."""
    family = socket.AF_INET6 if ":" in host else socket.AF_INET
    sock = socket.socket(family, socket.SOCK_STREAM)
    sock.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
    try:
        sock.bind((host, port))
    except OSError as e:
        sock.close()
        raise InputError(f"cannot listen on {host}:{port}: {e.strerror}") from None
    sock.listen(2048)
    return sock


class Collector:
    """``kinencode collect`` in a background thread of this process (for tests and the benchmark): start, stop."""

    def __init__(self, folder: str | Path, db: str | Path, *, host: str = "127.0.0.1", port: int = 0,
                 token: str | None = None) -> None:
        import uvicorn

        self.app = build_app(folder, db, token=token)
        self._sock = listen(host, port)
        self.port = self._sock.getsockname()[1]
        self.url = f"http://{host}:{self.port}/"
        self._server = uvicorn.Server(uvicorn.Config(self.app, log_level="warning", access_log=False,
                                                     lifespan="on", timeout_graceful_shutdown=5))
        self._thread = threading.Thread(target=self._server.run, kwargs={"sockets": [self._sock]}, daemon=True)
        self._thread.start()

    def stop(self) -> None:
        """Stop serving (requests in flight finish) and close the database."""
        self._server.should_exit = True
        self._thread.join(timeout=30)
        self._sock.close()
