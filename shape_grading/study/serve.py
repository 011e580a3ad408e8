"""``shape-grading study serve``: the browser study (seed §5, Fig. 4) served on this machine.

The page shows two distorted meshes side by side and the reference below them, turning in sync;
the subject picks the candidate closer to the reference, 6 Swiss rounds per object
(docs/tournament.md). Judgments go to the SQLite judgment store given with ``--db``. The server
itself is :mod:`shape_grading.study.server`; docs/running-a-study.md is the operator's guide.
"""
from __future__ import annotations

import ipaddress
import os
import secrets
import sys
from pathlib import Path

from ..errors import ShapeGradingError
from .designs import DEFAULT, DESIGNS
from .server.options import ABANDON_AFTER_MINUTES, MAX_NEW_SUBJECTS_PER_MINUTE, MIN_SCREEN_WIDTH
from .server.recruitment import PLATFORMS


def add_arguments(parser) -> None:
    """The ``shape-grading study`` actions (``serve``) and their options, added to ``parser``."""
    sub = parser.add_subparsers(dest="action", required=True, metavar="ACTION")
    serve_p = sub.add_parser("serve", help="serve the study page and its API (uvicorn)")
    serve_p.add_argument("--dataset", required=True, help="dataset folder (with dataset.json)")
    serve_p.add_argument("--db", required=True, help="SQLite judgment file (created if missing)")
    serve_p.add_argument("--host", default="127.0.0.1",
                         help="address to bind (default 127.0.0.1: this machine only)")
    serve_p.add_argument("--port", type=int, default=8000, help="port (default 8000)")
    serve_p.add_argument("--objects", default=None,
                         help="comma-separated objects to grade (default: every object)")
    serve_p.add_argument("--render", default="diffuse", choices=("diffuse", "mid", "specular"),
                         help="render style of this study (default diffuse)")
    serve_p.add_argument("--design", default=DEFAULT, choices=DESIGNS,
                         help="how sessions pick their pairs: swiss (the paper's tournament, "
                         "default), asap (active sampling) or random (docs/pairwise.md)")
    online = serve_p.add_argument_group("running it online (docs/running-a-study.md)")
    online.add_argument("--recruitment", choices=sorted(PLATFORMS),
                        help="participants arrive from this platform with their IDs in the URL "
                        "(prolific: PROLIFIC_PID, STUDY_ID, SESSION_ID; mturk: workerId, "
                        "assignmentId, hitId; generic: pid); a participant who comes back with "
                        "the same IDs (generic: and their browser's secret) resumes their subject")
    online.add_argument("--consent", metavar="FILE",
                        help="consent text that must be accepted before the first pair: Markdown "
                        "(HTML in it is shown as text), or plain text when FILE ends in .txt")
    online.add_argument("--completion-code", help="the code shown when a subject is done "
                        "(default: one generated per subject)")
    online.add_argument("--completion-url", help="link back to the platform shown with the code; "
                        "'{code}' in it is replaced by the code")
    online.add_argument("--objects-per-subject", type=int,
                        help="objects (sessions of 84 judgments) each subject grades "
                        "(default: every object)")
    online.add_argument("--catch-rate", type=float, default=0.0,
                        help="chance of a catch pair (the reference against a level-4 mesh of a "
                        "plainly visible kind) before each judgment (default 0)")
    online.add_argument("--target-sessions", type=int,
                        help="complete sessions wanted per object (shown on the admin page)")
    online.add_argument("--max-subjects", type=int,
                        help="subjects the study takes in all; later arrivals are told it is full "
                        "(default: no limit)")
    online.add_argument("--max-new-subjects-per-minute", type=int,
                        default=MAX_NEW_SUBJECTS_PER_MINUTE, metavar="N",
                        help="new subjects, and returns of known participants, accepted per "
                        f"minute from one address (default {MAX_NEW_SUBJECTS_PER_MINUTE}; 0: no "
                        "limit); the page waits and tries again")
    online.add_argument("--abandon-after", type=float, default=ABANDON_AFTER_MINUTES,
                        metavar="MINUTES",
                        help="an unfinished session without an answer for this long counts as "
                        f"abandoned on the admin page (default {ABANDON_AFTER_MINUTES:g})")
    online.add_argument("--min-screen-width", type=int, default=MIN_SCREEN_WIDTH, metavar="PX",
                        help="the page asks for a window at least this wide (CSS pixels; "
                        f"default {MIN_SCREEN_WIDTH}) instead of showing a broken layout")
    online.add_argument("--allowed-host", action="append", metavar="NAME",
                        help="Host name the server answers to (repeat for several), e.g. the "
                        "public name behind a reverse proxy; others get 400")
    online.add_argument("--admin-token-file", metavar="FILE",
                        help="read the admin token from FILE, or write a new one there (mode "
                        "0600) so that it stays the same across restarts; it is then never "
                        "printed")
    online.add_argument("--proxy", action="store_true",
                        help="behind a reverse proxy on this machine: trust its X-Forwarded-* "
                        "headers from 127.0.0.1")


# Host header names a loopback-bound study answers to (Starlette compares them without the port;
# an IPv6 literal keeps its brackets, as in "Host: [::1]:8000").
LOOPBACK_NAMES = ("127.0.0.1", "localhost", "[::1]")


def _is_loopback(host: str) -> bool:
    try:
        return ipaddress.ip_address(host).is_loopback
    except ValueError:  # a host name
        return host == "localhost"


def admin_token_from(path) -> str:
    """The token in ``path`` (stripped), or a new one written there with mode 0600."""
    path = Path(path)
    if path.is_file():
        token = path.read_text().strip()
        if len(token) < 16:
            raise ShapeGradingError(f"{path}: an admin token must be at least 16 characters")
        return token
    token = secrets.token_urlsafe(32)
    fd = os.open(path, os.O_WRONLY | os.O_CREAT | os.O_EXCL, 0o600)
    with os.fdopen(fd, "w") as out:
        out.write(token + "\n")
    return token


def serve(dataset, db, host="127.0.0.1", port=8000, objects=None, render="diffuse",
          admin_token=None, allowed_hosts=None, proxy=False, design=DEFAULT,
          admin_token_file=None, **study_options) -> None:
    """Build the app, print its URL (and the admin token when it was made here, not read from or
    written to ``admin_token_file``), and run uvicorn until interrupted.

    ``allowed_hosts``: Host names answered to (plus the loopback names for a loopback ``host``);
    default: the loopback names for a loopback ``host``, any name otherwise (with a warning).
    ``study_options`` go to :class:`~shape_grading.study.server.options.StudyOptions`.
    """
    import uvicorn

    from .server.app import create_app

    if allowed_hosts:
        hosts = list(allowed_hosts) + [h for h in LOOPBACK_NAMES if _is_loopback(host)]
    else:
        hosts = LOOPBACK_NAMES if _is_loopback(host) else None
    app = create_app(dataset, db, objects=objects, render=render, admin_token=admin_token,
                     allowed_hosts=hosts, design=design, **study_options)
    shown = f"[{host}]" if ":" in host else host
    print(f"Shape Grading study: http://{shown}:{port}/", flush=True)
    if admin_token_file is not None:
        print(f"admin token: in {admin_token_file}", flush=True)
    elif admin_token is None:
        print(f"admin token (Authorization: Bearer ...): {app.state.admin_token}", flush=True)
    print(f"admin page: http://{shown}:{port}/admin  export: http://{shown}:{port}/api/admin/export",
          flush=True)
    if allowed_hosts:
        print(f"answering to Host: {', '.join(hosts)}", flush=True)
    if not _is_loopback(host):
        print(f"warning: bound to {host}; other machines may reach this study"
              + ("" if allowed_hosts else " under any host name (--allowed-host NAME limits it)"),
              file=sys.stderr)
    for warning in app.state.study.options.warnings():
        print(f"warning: {warning}", file=sys.stderr)
    # no access log: it would hold the platform IDs of the study URLs (and cost every request)
    uvicorn.run(app, host=host, port=port, log_level="warning", access_log=False,
                proxy_headers=proxy, forwarded_allow_ips="127.0.0.1" if proxy else None)


def main(args) -> int:
    """``shape-grading study serve`` with the parsed ``args``: checks the options, then serves
    until stopped; returns the exit status."""
    if not 0 < args.port < 65536:
        raise ShapeGradingError(f"--port must be in 1..65535, got {args.port}")
    objects = [o.strip() for o in args.objects.split(",") if o.strip()] if args.objects else None
    if args.objects is not None and not objects:
        raise ShapeGradingError("--objects: no object names given")
    consent = None
    if args.consent:
        try:
            consent = Path(args.consent).read_text(encoding="utf-8").strip()
        except (OSError, UnicodeDecodeError) as exc:
            raise ShapeGradingError(f"{args.consent}: cannot read the consent text ({exc})") from None
        if not consent:
            raise ShapeGradingError(f"{args.consent}: the consent text is empty")
    token = admin_token_from(args.admin_token_file) if args.admin_token_file else None
    serve(args.dataset, args.db, args.host, args.port, objects, args.render, admin_token=token,
          design=args.design, admin_token_file=args.admin_token_file,
          allowed_hosts=args.allowed_host, proxy=args.proxy, recruitment=args.recruitment,
          consent=consent, completion_code=args.completion_code,
          consent_format="text" if args.consent and args.consent.lower().endswith(".txt")
          else "markdown",
          completion_url=args.completion_url, catch_rate=args.catch_rate,
          objects_per_subject=args.objects_per_subject, target_sessions=args.target_sessions,
          max_subjects=args.max_subjects,
          max_new_subjects_per_minute=args.max_new_subjects_per_minute,
          abandon_after=args.abandon_after, min_screen_width=args.min_screen_width)
    return 0
