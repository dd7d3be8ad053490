"""The experiment scripts (``experiments/*.py``) as modules, for their smoke tests."""

from __future__ import annotations

import importlib.util
from pathlib import Path
from types import ModuleType

import pytest

EXPERIMENTS = Path(__file__).resolve().parents[2] / "experiments"


@pytest.fixture
def load_experiment(monkeypatch):
    """``load_experiment("bench_speed")``: the script as a module, with ``experiments/`` on
    ``sys.path`` for the test's duration (the scripts import their ``common`` helpers)."""
    monkeypatch.syspath_prepend(str(EXPERIMENTS))

    def load(name: str) -> ModuleType:
        spec = importlib.util.spec_from_file_location(f"_exp_{name}", EXPERIMENTS / f"{name}.py")
        if spec is None or spec.loader is None:
            raise FileNotFoundError(EXPERIMENTS / f"{name}.py")
        module = importlib.util.module_from_spec(spec)
        spec.loader.exec_module(module)
        return module

    return load
