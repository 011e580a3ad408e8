"""``shape-grading study serve``: the browser study (seed §5, Fig. 4) served on this machine.

The page shows two distorted meshes side by side and the reference below them, turning in sync;
the subject picks the candidate closer to the reference, 6 Swiss rounds per object (docs/tournament.md).
Judgments go to the SQLite judgment store given with ``--db``.
"""
from __future__ import annotations

import ipaddress
import sys

from ..errors import ShapeGradingError
from .designs import DEFAULT, DESIGNS


def add_arguments(parser) -> None:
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


# Host header names a loopback-bound study answers to (Starlette compares them without the port;
# an IPv6 literal keeps its brackets, as in "Host: [::1]:8000").
LOOPBACK_NAMES = ("127.0.0.1", "localhost", "[::1]")


def _is_loopback(host: str) -> bool:
    try:
        return ipaddress.ip_address(host).is_loopback
    except ValueError:  # a host name
        return host == "localhost"


def serve(dataset, db, host="127.0.0.1", port=8000, objects=None, render="diffuse",
          admin_token=None, design=DEFAULT) -> None:
    """Build the app, print its URL and admin token, and run uvicorn until interrupted."""
    import uvicorn

    from .app import create_app

    app = create_app(dataset, db, objects=objects, render=render, admin_token=admin_token,
                     allowed_hosts=LOOPBACK_NAMES if _is_loopback(host) else None,
                     design=design)
    shown = f"[{host}]" if ":" in host else host
    print(f"Shape Grading study: http://{shown}:{port}/", flush=True)
    print(f"admin token (Authorization: Bearer ...): {app.state.admin_token}", flush=True)
    print(f"admin export: http://{shown}:{port}/api/admin/export", flush=True)
    if not _is_loopback(host):
        print(f"warning: bound to {host}; other machines may reach this study", file=sys.stderr)
    uvicorn.run(app, host=host, port=port, log_level="warning")


def main(args) -> int:
    if not 0 < args.port < 65536:
        raise ShapeGradingError(f"--port must be in 1..65535, got {args.port}")
    objects = [o.strip() for o in args.objects.split(",") if o.strip()] if args.objects else None
    if args.objects is not None and not objects:
        raise ShapeGradingError("--objects: no object names given")
    serve(args.dataset, args.db, args.host, args.port, objects, args.render, design=args.design)
    return 0
