"""``kinepose warmup`` and the first-run message (kinepose_torch/cli/warmup.py, ik/warmup.py)."""

from __future__ import annotations

import pytest

from kinepose_torch.cli import warmup as cli_warmup
from kinepose_torch.cli.main import main
from kinepose_torch.kernels import support


def test_first_run_compiles_in_the_background_and_fits_on_torch(monkeypatch, capsys):
    spawned = []
    monkeypatch.setattr(support, "kernels_cached", lambda: False)
    with cli_warmup.first_run("fit", background=True, spawn=lambda: spawned.append(1)):
        assert not support.kernels_enabled("lm") and not support.kernels_enabled("setup")
    assert spawned == [1]
    assert cli_warmup.BACKGROUND_MESSAGE in capsys.readouterr().err
    assert support.kernels_enabled("lm") == support.numba_available()  # restored
    with cli_warmup.first_run("fit", background=False, spawn=lambda: spawned.append(2)):
        assert support.kernels_enabled("lm") == support.numba_available()
    assert spawned == [1]
    assert cli_warmup.COMPILE_MESSAGE in capsys.readouterr().err
    with cli_warmup.first_run("formats", background=True, spawn=lambda: spawned.append(3)):
        pass
    monkeypatch.setattr(support, "kernels_cached", lambda: True)
    with cli_warmup.first_run("demo", background=True, spawn=lambda: spawned.append(4)):
        pass
    assert spawned == [1] and capsys.readouterr().err == ""


def test_kernels_cached_without_numba_is_true(monkeypatch):
    monkeypatch.setitem(support._STATE, "numba", False)
    assert support.kernels_cached()


@pytest.mark.skipif(not support.numba_available(), reason="numba not installed")
def test_warmup_command_leaves_the_cache_complete(capsys):
    """Runs every kernel once (loaded from the cache the other tests filled: no recompile)."""
    assert main(["warmup"]) == 0
    out = capsys.readouterr().out
    assert "kinepose warmup: kernels" in out
    assert support.kernels_cached()
