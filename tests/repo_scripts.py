"""Load the repository's scripts and benchmarks (files outside any package) as modules for tests."""

from __future__ import annotations

import importlib.util
import sys
from pathlib import Path
from types import ModuleType

ROOT = Path(__file__).resolve().parents[1]


def load_script(path: str, name: str | None = None) -> ModuleType:
    """The module of ``ROOT / path`` (e.g. ``"scripts/tune_at_parity.py"``), registered in ``sys.modules``
    under ``name`` (default: the file's stem plus ``_script``), since dataclasses look their module up."""
    spec = importlib.util.spec_from_file_location(name or f"{Path(path).stem}_script", ROOT / path)
    module = importlib.util.module_from_spec(spec)
    sys.modules[spec.name] = module
    spec.loader.exec_module(module)
    return module
