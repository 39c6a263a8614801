"""The review web app (FastAPI): the page, the HTTP API it uses, the pictures from inside the dataset.

API (docs/review-api.md has the fields)::

    GET  /api/queue/next?reviewer=R[&label=&source=&split=&decision=&after=]   -> {"id", "progress"}
    GET  /api/samples/{id}                          the sample: label, flags, rule values, caption, images
    GET  /api/samples/{id}/images/{name}            bev.png, front_view.png (and their _plain twins)
    POST /api/samples/{id}/decisions                {"reviewer", "decision", "label", "reason", "caption", ...}
    POST /api/undo                                  {"reviewer"}: undo that reviewer's latest decision
    GET  /api/stats                                 counts, reasons, relabels, agreement (Cohen's kappa)
    GET  /api/config                                labels, reject reasons

Safety: a POST must carry ``Content-Type: application/json`` and, where the browser says where it comes
from (``Origin``, ``Sec-Fetch-Site``), come from this page's origin; with a token every request must
carry it (``Authorization: Bearer``, or the cookie the page gets from ``/?token=``); sample ids are
checked names and images are resolved inside the dataset folder.
"""

from __future__ import annotations

import hmac
from pathlib import Path
from urllib.parse import urlsplit

from fastapi import FastAPI, Request
from fastapi.exceptions import RequestValidationError
from fastapi.responses import FileResponse, JSONResponse, RedirectResponse, Response
from pydantic import BaseModel, ConfigDict

from drivemrp.dataset_format import sample_file
from drivemrp.errors import DriveMRPError
from drivemrp.risk_labels import LABEL_WORDS, LABELS_IN_ORDER
from drivemrp.review.review_stats import review_statistics
from drivemrp.review.sample_view import SERVED_IMAGES, sample_view
from drivemrp.review.session import ReviewRefused, ReviewSession
from drivemrp.safe_paths import UnsafePathError

STATIC_DIR = Path(__file__).resolve().parent / "static"
STATIC_FILES = {"review.js": "text/javascript", "review.css": "text/css"}
TOKEN_COOKIE = "drivemrp_review_token"
MAX_BODY_BYTES = 1024 * 1024   # a decision is a few hundred bytes; an edited caption a few KiB


class DecisionIn(BaseModel):
    model_config = ConfigDict(extra="forbid")
    reviewer: str
    decision: str
    label: str | None = None
    reason: str | None = None
    note: str | None = None
    caption: str | None = None
    fingerprint: str | None = None


class UndoIn(BaseModel):
    model_config = ConfigDict(extra="forbid")
    reviewer: str


def _same_secret(given: str, token: str) -> bool:
    """Constant-time comparison; bytes, so a header with non-ASCII characters is a mismatch, not a crash."""
    return hmac.compare_digest(given.encode("utf-8", "surrogateescape"), token.encode("utf-8"))


LOOPBACK_NAMES = ("localhost", "127.0.0.1", "::1")


def _host_name(host_header: str) -> str:
    """``Host`` header -> the name without the port: ``localhost:8765`` -> ``localhost``, ``[::1]:80`` -> ``::1``."""
    return (urlsplit(f"//{host_header}").hostname or "") if host_header else ""


def _allowed_host(request: Request, served_host: str) -> bool:
    """Without a token the Host header is what stands between the API and a DNS-rebinding page (a name of the
    attacker's that resolves to 127.0.0.1 makes the browser call this server "same-origin"): only the
    loopback names and the address the server was bound to are answered."""
    name = _host_name(request.headers.get("host", ""))
    return bool(name) and (name in LOOPBACK_NAMES or name.endswith(".localhost") or name == served_host)


def _same_origin(request: Request) -> bool:
    site = request.headers.get("sec-fetch-site")
    if site is not None and site not in ("same-origin", "none"):
        return False
    origin = request.headers.get("origin")
    if origin is None:
        return True  # not a browser's cross-site request (scripts, curl); those need the token where one is set
    host = request.headers.get("host", "")
    return urlsplit(origin).netloc == host


def create_app(session: ReviewSession, *, token: str | None = None, default_reviewer: str = "",
               served_host: str = "127.0.0.1") -> FastAPI:
    """The app over one review session. ``token``: the secret every request must carry (None: none, and then
    only requests naming a loopback host or ``served_host`` in their Host header are answered)."""
    app = FastAPI(title="DriveMRP review", version="1",
                  description="Accept, reject and relabel the samples of a DriveMRP dataset.",
                  docs_url=None, redoc_url=None)   # the docs page loads scripts from a CDN: none here
    _add_guards(app, token=token, served_host=served_host)
    _add_error_handlers(app)
    _add_page(app)
    _add_api(app, session, default_reviewer)
    return app


def _add_guards(app: FastAPI, *, token: str | None, served_host: str) -> None:
    """Every request through the checks of the module docstring; every answer unframeable and uncached."""
    @app.middleware("http")
    async def harden(request: Request, call_next):
        response = await guard(request, call_next)
        # Never inside another site's frame (clickjacking of the decision buttons).
        response.headers["X-Frame-Options"] = "DENY"
        response.headers["Content-Security-Policy"] = "frame-ancestors 'none'"
        return response

    async def guard(request: Request, call_next):
        path = request.scope.get("raw_path", b"").decode("latin-1")
        if ".." in path or "%2f" in path.lower() or "%5c" in path.lower():
            return JSONResponse({"detail": "path refused: no '..' or encoded slashes"}, status_code=400)
        if token is None and not _allowed_host(request, served_host):
            return JSONResponse({"detail": "Host refused: without a token only localhost is served"},
                                status_code=421)
        if token is not None:
            given = request.headers.get("authorization", "").removeprefix("Bearer ").strip() or \
                request.cookies.get(TOKEN_COOKIE, "")
            query_token = request.query_params.get("token", "")
            if request.url.path == "/" and query_token and _same_secret(query_token, token):
                response = RedirectResponse("/", status_code=303)
                response.set_cookie(TOKEN_COOKIE, token, httponly=True, samesite="strict")
                return response
            if not _same_secret(given, token):
                return JSONResponse({"detail": "a token is required: open /?token=... once, or send "
                                               "'Authorization: Bearer <token>'"}, status_code=401)
        if request.method not in ("GET", "HEAD"):
            length = request.headers.get("content-length")
            if length is None or not length.isdigit():
                return JSONResponse({"detail": "a request body needs a Content-Length"}, status_code=411)
            if int(length) > MAX_BODY_BYTES:
                return JSONResponse({"detail": f"request body over {MAX_BODY_BYTES // 1024} KiB"}, status_code=413)
            if request.headers.get("content-type", "").split(";")[0].strip().lower() != "application/json":
                return JSONResponse({"detail": "expected Content-Type: application/json"}, status_code=415)
            if not _same_origin(request):
                return JSONResponse({"detail": "cross-origin request refused"}, status_code=403)
        response = await call_next(request)
        response.headers["X-Content-Type-Options"] = "nosniff"
        response.headers["Cache-Control"] = response.headers.get("Cache-Control", "no-store")
        return response


def _add_error_handlers(app: FastAPI) -> None:
    @app.exception_handler(ReviewRefused)
    async def refused(request: Request, exc: ReviewRefused):
        return JSONResponse({"detail": str(exc)}, status_code=exc.status)

    @app.exception_handler(RequestValidationError)
    async def invalid(request: Request, exc: RequestValidationError):
        # FastAPI's own answer echoes the input, and an input holding NaN or Infinity (which Python's JSON
        # reader accepts) cannot be written back as JSON: a bare 500. Say where and what, never the input.
        problems = [f"{'.'.join(str(part) for part in error.get('loc', ()))}: {error.get('msg', 'invalid')}"
                    for error in exc.errors()]
        return JSONResponse({"detail": problems}, status_code=422)

    @app.exception_handler(DriveMRPError)
    async def unreadable(request: Request, exc: DriveMRPError):
        # A sample's files on disk are not what the dataset promises (a link out of it, a corrupt file):
        # the reviewer gets the reason, not a bare 500.
        return JSONResponse({"detail": str(exc)}, status_code=403 if isinstance(exc, UnsafePathError) else 422)


def _add_page(app: FastAPI) -> None:
    @app.get("/", include_in_schema=False)
    def page():
        return FileResponse(STATIC_DIR / "index.html", media_type="text/html")

    @app.get("/static/{name}", include_in_schema=False)
    def static(name: str):
        if name not in STATIC_FILES:
            return JSONResponse({"detail": f"no static file {name!r}"}, status_code=404)
        return FileResponse(STATIC_DIR / name, media_type=STATIC_FILES[name])

    @app.get("/favicon.ico", include_in_schema=False)
    def favicon():
        return Response(status_code=204)


def _add_api(app: FastAPI, session: ReviewSession, default_reviewer: str) -> None:
    @app.get("/api/health")
    def health():
        return {"ok": True}

    @app.get("/api/config")
    def config():
        return {"labels": list(LABELS_IN_ORDER), "label_words": LABEL_WORDS,
                "reject_reasons": list(session.config.reject_reasons), "default_reviewer": default_reviewer,
                "dataset": str(session.data_dir.name), "samples": len(session.index),
                "sources": sorted(set(session.index.source)), "splits": sorted(set(session.index.split))}

    @app.get("/api/queue/next")
    def queue_next(reviewer: str, label: str | None = None, source: str | None = None, split: str | None = None,
                   decision: str = "undecided", after: str | None = None):
        sample_id = session.next_sample(reviewer, label=label or None, source=source or None, split=split or None,
                                        decision=decision, after=after or None)
        return {"id": sample_id, "progress": session.progress()}

    @app.get("/api/samples/{sample_id}")
    def sample(sample_id: str):
        return sample_view(session, sample_id)

    @app.get("/api/samples/{sample_id}/images/{name}")
    def image(sample_id: str, name: str):
        position = session.position(sample_id)
        if name not in SERVED_IMAGES:
            return JSONResponse({"detail": f"image {name!r}: expected one of {', '.join(SERVED_IMAGES)}"},
                                status_code=404)
        path = sample_file(session.data_dir, str(session.index.split[position]), sample_id, name, where="request")
        if not path.is_file():
            return JSONResponse({"detail": f"sample '{sample_id}' has no {name}"}, status_code=404)
        return FileResponse(path, media_type="image/png", headers={"Cache-Control": "private, max-age=3600"})

    @app.post("/api/samples/{sample_id}/decisions")
    def decide(sample_id: str, body: DecisionIn):
        event = session.decide(sample_id, reviewer=body.reviewer, decision=body.decision, label=body.label,
                               reason=body.reason, note=body.note, caption=body.caption,
                               fingerprint=body.fingerprint)
        return {"event_id": event.event_id, "sample_id": sample_id, "decision": event.decision,
                "time_utc": event.time_utc}

    @app.post("/api/undo")
    def undo(body: UndoIn):
        event = session.undo(body.reviewer)
        return {"event_id": event.event_id, "undone_event_id": event.undoes, "sample_id": event.sample_id}

    @app.get("/api/stats")
    def stats():
        return review_statistics(session)
