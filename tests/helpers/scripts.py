"""Python files that are scripts, not package modules (``benchmarks/``, ``examples/``), loaded
as modules for the tests that exercise them."""
from __future__ import annotations

import importlib.util
import sys
from pathlib import Path
from types import ModuleType

ROOT = Path(__file__).resolve().parents[2]


def load_script(path: Path) -> ModuleType:
    """The file ``path`` executed as a module named by its stem (registered in ``sys.modules``,
    which dataclasses and pickling need)."""
    spec = importlib.util.spec_from_file_location(path.stem, path)
    module = importlib.util.module_from_spec(spec)
    sys.modules[path.stem] = module
    spec.loader.exec_module(module)
    return module


def load_benchmark(name: str) -> ModuleType:
    """The module ``benchmarks/{name}.py``."""
    return load_script(ROOT / "benchmarks" / f"{name}.py")
