"""The kernels' cache folder: keyed by the kernels' source, numba's own setting untouched."""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import pytest

pytest.importorskip("numba")

from kinepose_torch.kernels import jit  # noqa: E402


def test_cache_folder_is_named_after_the_kernel_source() -> None:
    folder = jit.kernel_cache_dir()
    assert Path(folder).name == f"kinepose-kernels-{jit.source_hash()}"
    assert len(jit.source_hash()) == 16
    assert os.path.isdir(folder)


def test_kernels_cache_there_and_numba_setting_is_restored() -> None:
    import numba

    from kinepose_torch.kernels import lm_loop

    index = Path(lm_loop.lm_run._cache._cache_file._index_path)
    assert Path(jit.kernel_cache_dir()) in index.parents
    assert numba.config.CACHE_DIR != jit.kernel_cache_dir()  # set only while decorating


def test_user_cache_dir_is_kept_as_the_parent(tmp_path: Path) -> None:
    code = ("from kinepose_torch.kernels import jit; print(jit.kernel_cache_dir())")
    env = dict(os.environ, NUMBA_CACHE_DIR=str(tmp_path))
    out = subprocess.run([sys.executable, "-c", code], env=env, capture_output=True,
                         text=True, check=True).stdout.strip()
    assert Path(out).parent == tmp_path


def test_a_changed_kernel_source_changes_the_folder(tmp_path: Path,
                                                    monkeypatch: pytest.MonkeyPatch) -> None:
    for path in Path(jit.__file__).parent.glob("*.py"):
        (tmp_path / path.name).write_bytes(path.read_bytes())
    monkeypatch.setattr(jit, "_KERNELS", tmp_path)
    jit.source_hash.cache_clear()
    try:
        same = jit.source_hash()
        (tmp_path / "lm_loop.py").write_text((tmp_path / "lm_loop.py").read_text() + "\n# edit\n")
        jit.source_hash.cache_clear()
        assert jit.source_hash() != same
    finally:
        jit.source_hash.cache_clear()
