"""``shape-grading`` command line: one subcommand per pipeline step.

Each subcommand lives in its own module exposing ``add_arguments(parser)`` and
``main(args) -> int``; a module is imported only when its command runs, so
``shape-grading scores`` does not pay for importing the mesh libraries.
"""
from __future__ import annotations

import argparse
import errno
import importlib
import sys

from . import __version__
from .errors import ShapeGradingError
from .fileio import RESUME_HINT
from .versions import NUMERICAL, versions

# command -> (module, one-line help)
COMMANDS = {
    "build": ("shape_grading.dataset.build", "generate the distorted dataset from a manifest"),
    "import-official": ("shape_grading.dataset.official", "import the published Shape Grading release"),
    "import-scores": ("shape_grading.dataset.scores_import", "import a table of human scores and its meshes as a dataset"),
    "measure": ("shape_grading.benchmark.measure", "compute every metric for every distorted mesh"),
    "import-values": ("shape_grading.benchmark.imported", "add a metric's values computed elsewhere to the measure table"),
    "check-metric": ("shape_grading.benchmark.check", "check a metric's properties on the quick dataset"),
    "compare": ("shape_grading.comparison.command", "score your own test mesh against its reference"),
    "distort": ("shape_grading.dataset.distort", "apply one Table 1 distortion to any mesh, as build does"),
    "simulate": ("shape_grading.study.simulate", "play tournament sessions with simulated observers"),
    "scores": ("shape_grading.study.scores", "aggregate judgments into human scores"),
    "plan-study": ("shape_grading.benchmark.plan", "how many subjects a study needs, by simulation"),
    "train-weights": ("shape_grading.benchmark.train", "learn human-adjusted SAUCD weights"),
    "report": ("shape_grading.benchmark.report", "correlation tables, figures and index.html"),
    "run": ("shape_grading.run", "the main job: build, measure, score, train, report"),
    "study": ("shape_grading.study.serve", "serve the browser study"),
}


def _top_parser() -> argparse.ArgumentParser:
    lines = "\n".join(f"  {name:<16}{help_}" for name, (_, help_) in COMMANDS.items())
    return argparse.ArgumentParser(
        prog="shape-grading",
        description="Shape Grading: human-aligned evaluation of 3D shape metrics.",
        epilog=f"commands:\n{lines}\n\nRun 'shape-grading COMMAND --help' for a command's options.",
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )


def version_text() -> str:
    """``shape-grading VERSION`` and one line per numerical dependency (versions.NUMERICAL)."""
    found = versions(NUMERICAL, missing="not installed")
    return "\n".join([f"shape-grading {__version__}"] + [f"{k} {v}" for k, v in found.items()])


def _user_error(exc: Exception) -> bool:
    """A ShapeGradingError, or a bad mesh (``meshinput.MeshError``; that package is looked up only
    once a command has imported it, so light commands do not load the mesh libraries)."""
    mesh_error = getattr(sys.modules.get("meshinput"), "MeshError", ())
    return isinstance(exc, (ShapeGradingError, mesh_error))


def main(argv: list[str] | None = None) -> int:
    """The ``shape-grading`` command: run the subcommand of ``argv`` (default: the process's
    arguments) and return its exit status (2 for bad input, with one line on stderr)."""
    argv = sys.argv[1:] if argv is None else list(argv)
    if argv[:1] in (["--version"], ["-V"]):
        print(version_text())
        return 0
    if not argv or argv[0] not in COMMANDS:
        parser = _top_parser()
        parser.add_argument("--version", "-V", action="store_true",
                            help="print the version and those of the numerical dependencies")
        parser.add_argument("command", choices=list(COMMANDS))
        parser.parse_args(argv[:1])  # prints usage / help and exits
        return 2
    name = argv[0]
    module = importlib.import_module(COMMANDS[name][0])
    parser = argparse.ArgumentParser(prog=f"shape-grading {name}", description=COMMANDS[name][1])
    module.add_arguments(parser)
    args = parser.parse_args(argv[1:])
    try:
        return int(module.main(args) or 0)
    except Exception as exc:
        if _disk_full(exc):   # a write outside fileio's atomic writes (which name their file)
            where = getattr(exc, "filename", None) or "an output file"
            exc = f"cannot write {where}: {exc.strerror}; {RESUME_HINT}"
        elif not _user_error(exc):
            raise
        print(f"shape-grading {name}: error: {exc}", file=sys.stderr)
        return 2


def _disk_full(exc: Exception) -> bool:
    """An OSError of a full disk or an exceeded quota that is not already a ShapeGradingError."""
    return (isinstance(exc, OSError) and not isinstance(exc, ShapeGradingError)
            and exc.errno in (errno.ENOSPC, errno.EDQUOT))


if __name__ == "__main__":
    sys.exit(main())
