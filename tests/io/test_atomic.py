"""atomic_path: the temporary file keeps the suffix, appears only on success, never clobbers."""

from __future__ import annotations

import pytest

from kinepose_torch.io.atomic import atomic_path


def test_atomic_path_renames_on_success_and_keeps_suffix(tmp_path):
    out = tmp_path / "movie.gif"
    with atomic_path(out) as tmp:
        assert tmp.parent == tmp_path and tmp.suffix == ".gif" and tmp.name.startswith(".")
        assert not out.exists()
        tmp.write_bytes(b"GIF89a")
    assert out.read_bytes() == b"GIF89a"
    assert [p.name for p in tmp_path.iterdir()] == ["movie.gif"]


def test_atomic_path_failure_and_no_clobber(tmp_path):
    out = tmp_path / "plot.png"
    with pytest.raises(RuntimeError, match="boom"):
        with atomic_path(out) as tmp:
            tmp.write_bytes(b"half")
            raise RuntimeError("boom")
    assert list(tmp_path.iterdir()) == []
    out.write_bytes(b"old")
    with pytest.raises(FileExistsError, match="overwrite"):
        with atomic_path(out):
            pass
    with pytest.raises(FileExistsError):  # appeared while writing: still not clobbered
        with atomic_path(tmp_path / "late.png") as tmp:
            tmp.write_bytes(b"new")
            (tmp_path / "late.png").write_bytes(b"someone else's")
    assert (tmp_path / "late.png").read_bytes() == b"someone else's"
    with atomic_path(out, overwrite=True) as tmp:
        tmp.write_bytes(b"new")
    assert out.read_bytes() == b"new"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["late.png", "plot.png"]


def test_unwritable_folder_names_the_output_not_the_temporary_file(tmp_path, monkeypatch):
    import tempfile

    def refuse(*args, **kwargs):
        raise PermissionError(13, "Permission denied", str(tmp_path / ".x.bvh.abc.tmp.bvh"))

    monkeypatch.setattr(tempfile, "mkstemp", refuse)
    with pytest.raises(PermissionError) as e:
        with atomic_path(tmp_path / "x.bvh"):
            pass
    assert str(tmp_path / "x.bvh") in str(e.value) and ".tmp" not in str(e.value)
    assert "Errno" not in str(e.value)
