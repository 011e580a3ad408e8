"""``shape-grading compare``: one pair (a table, JSON or CSV on standard output) or a ``--pairs``
batch (a resumable results table); the work is done by :mod:`.api` and :mod:`.pairs`."""
from __future__ import annotations

import json
import sys

from metrics.rendered import write_view_pairs

from ..errors import ShapeGradingError
from ..executors import EXECUTORS
from .api import FORMATS, compare, csv_text, failed, strict_json, table
from ..benchmark.metric_calls import METRICS_HELP, add_plugin_argument
from ..benchmark.resumable import print_summary
from .pairs import compare_pairs


def add_arguments(parser) -> None:
    """The options of ``shape-grading compare``, added to ``parser``."""
    parser.add_argument("test", nargs="?", help="test mesh (e.g. your reconstruction)")
    parser.add_argument("reference", nargs="?", help="reference mesh (the ground truth)")
    parser.add_argument("--pairs", help="CSV of pairs (columns test, reference, optional name)")
    parser.add_argument("--out", help="results CSV of a --pairs batch (resumable)")
    parser.add_argument("--metrics", default="default", help=METRICS_HELP)
    parser.add_argument("--format", choices=FORMATS, default="table", help="output of one pair")
    parser.add_argument("--views", metavar="DIR",
                        help="also write the rendered views of one pair into DIR: view_NN.png "
                             "(test | reference) and views.json (render_ssim's 12 cameras)")
    parser.add_argument("--saucd-weights", help="weights JSON for saucd_weighted (default all ones)")
    parser.add_argument("--ssfid-weights",
                        help="Clsshapenet_128.pth for ssfid (or env SHAPE_GRADING_SSFID_WEIGHTS)")
    parser.add_argument("--saucd-resolution", type=int, metavar="N",
                        help="decimate meshes above N vertices to N for the spectral metrics only")
    parser.add_argument("--max-vertices", type=int, metavar="N",
                        help="SAUCD vertex limit (default 20000 or env SHAPE_GRADING_MAX_VERTICES)")
    parser.add_argument("--samples", type=int, default=30_000,
                        help="surface samples per mesh for the distance metrics")
    parser.add_argument("--seed", type=int, default=0, help="sampling seed")
    parser.add_argument("--jobs", type=int, help="worker processes of a batch (default: all cores)")
    parser.add_argument("--executor", choices=EXECUTORS, default="local")
    parser.add_argument("--scheduler", help="Dask scheduler address tcp://host:port (--executor dask)")
    add_plugin_argument(parser)


def main(args) -> int:
    """``shape-grading compare`` with the parsed ``args``; returns the exit status."""
    if args.saucd_resolution is not None and args.saucd_resolution < 4:
        raise ShapeGradingError("--saucd-resolution must be at least 4")
    settings = dict(samples=args.samples, seed=args.seed, saucd_weights=args.saucd_weights,
                    ssfid_weights=args.ssfid_weights, saucd_resolution=args.saucd_resolution,
                    max_vertices=args.max_vertices, metric_modules=args.metric_module)
    if args.pairs:
        if args.test or args.reference:
            raise ShapeGradingError("give either TEST REFERENCE or --pairs CSV, not both")
        if args.views:
            raise ShapeGradingError("--views is for one pair, not for --pairs batches")
        if not args.out:
            raise ShapeGradingError("--pairs needs --out RESULTS.csv")
        return main_batch(args, settings)
    if not (args.test and args.reference):
        raise ShapeGradingError("give a TEST and a REFERENCE mesh, or --pairs CSV --out CSV")
    if args.out or args.jobs or args.scheduler or args.executor != "local":
        raise ShapeGradingError("--out, --jobs, --executor and --scheduler are for --pairs batches")
    result = compare(args.test, args.reference, args.metrics, progress=True, **settings)
    if args.format == "json":
        print(json.dumps(strict_json(result), indent=2, allow_nan=False))
    elif args.format == "csv":
        sys.stdout.write(csv_text(result))
    else:
        print(table(result))
    for name in failed(result):
        print(f"{name}: {result['errors'][name]}", file=sys.stderr)
    if args.views:
        written = write_view_pairs(args.test, args.reference, args.views)
        print(f"views: {len(written)} view pairs (test | reference) in {args.views}",
              file=sys.stderr)
    return 1 if failed(result) else 0


def main_batch(args, settings: dict) -> int:
    """``shape-grading compare --pairs``: run the batch, print a summary, exit 1 if a row failed."""
    if args.jobs is not None and args.jobs < 1:
        raise ShapeGradingError("--jobs must be at least 1")
    csv = compare_pairs(args.pairs, args.out, metrics=args.metrics, jobs=args.jobs,
                        executor=args.executor, scheduler=args.scheduler, **settings)
    return print_summary(csv, "rows", lambda row: row.name)
