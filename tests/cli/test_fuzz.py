"""Fuzz: malformed files of every supported type and odd arrays, through the readers and the CLI.

Every case must end in a result or one clear line: the readers return arrays or raise
``ValueError``; ``kinepose fit`` exits 0 with a finite output or exits 1 with one
``kinepose fit: error: ...`` line (no traceback, no "internal error"), never leaves a
half-written or temporary file, never touches the input or an existing output; a folder with
one bad file still writes the good one and reports the bad one. Bounded and derandomised
(``derandomize=True``) so the run is fast and reproducible.
"""

from __future__ import annotations

import contextlib
import io
import json
import os
import tempfile
import warnings
from pathlib import Path

import numpy as np
import pytest
import torch

hypothesis = pytest.importorskip("hypothesis")
from hypothesis import HealthCheck, given, settings  # noqa: E402
from hypothesis import strategies as st  # noqa: E402

import kinepose_torch as kp  # noqa: E402
from kinepose_torch.cli.main import main  # noqa: E402
from kinepose_torch.eval.synthetic import paper_sequences  # noqa: E402
from kinepose_torch.io.readers import read_keypoints  # noqa: E402
from kinepose_torch.io.tables import read_npz  # noqa: E402
from kinepose_torch.keypoints.formats import load_keypoint_format  # noqa: E402

NAMES = list(load_keypoint_format("h36m17").keypoints)
# KINEPOSE_FUZZ=N multiplies the example counts and draws fresh random cases (a campaign):
# KINEPOSE_FUZZ=50 python -m pytest tests/cli/test_fuzz.py
SCALE = int(os.environ.get("KINEPOSE_FUZZ", "0") or 0)
FAST = dict(deadline=None, derandomize=not SCALE, database=None,
            suppress_health_check=[HealthCheck.too_slow, HealthCheck.data_too_large])


def _n(default: int) -> int:
    return default * max(SCALE, 1)


def _clip() -> np.ndarray:
    sk = kp.load_skeleton(dtype=torch.float64)
    return (paper_sequences(sk, seed=7, frames=2).keypoints[0] * 1000.0).numpy()  # mm, Z up


CLIP = _clip()  # (2, 17, 3): h36m17's defaults, so the valid files fit without options


# ------------------------------------------------------------------ valid files of each type
def _txt(p: np.ndarray) -> bytes:
    return "\n\n".join("\n".join(" ".join(f"{v:.6f}" for v in k) for k in f) for f in p).encode()


def _csv_wide(p: np.ndarray) -> bytes:
    head = "time," + ",".join(f"{n}_{a}" for n in NAMES for a in "xyz")
    rows = [f"{t / 30:.5f}," + ",".join(f"{v:.5f}" for v in f.reshape(-1)) for t, f in enumerate(p)]
    return "\n".join([head] + rows).encode()


def _csv_tidy(p: np.ndarray) -> bytes:
    rows = ["frame,keypoint,x,y,z,confidence"]
    rows += [f"{t},{n},{k[0]:.5f},{k[1]:.5f},{k[2]:.5f},0.9" for t, f in enumerate(p)
             for n, k in zip(NAMES, f, strict=True)]
    return "\n".join(rows).encode()


def _json(p: np.ndarray) -> bytes:
    frames = [{"landmarks": [{"x": float(k[0]), "y": float(k[1]), "z": float(k[2]),
                              "visibility": 0.9} for k in f]} for f in p]
    return json.dumps({"fps": 30, "frames": frames}).encode()


def _trc(p: np.ndarray) -> bytes:
    n = p.shape[1]
    lines = ["PathFileType\t4\t(X/Y/Z)\tfuzz.trc",
             "DataRate\tCameraRate\tNumFrames\tNumMarkers\tUnits\tOrigDataRate",
             f"30\t30\t{len(p)}\t{n}\tmm\t30",
             "Frame#\tTime\t" + "\t\t\t".join(NAMES) + "\t\t",
             "\t\t" + "\t".join(f"{a}{i + 1}" for i in range(n) for a in "XYZ")]
    lines += [f"{t + 1}\t{t / 30:.5f}\t" + "\t".join(f"{v:.5f}" for v in f.reshape(-1))
              for t, f in enumerate(p)]
    return "\n".join(lines).encode()


def _npy(p: np.ndarray) -> bytes:
    b = io.BytesIO()
    np.save(b, p)
    return b.getvalue()


def _npz(p: np.ndarray) -> bytes:
    b = io.BytesIO()
    np.savez(b, keypoints=p, fps=np.array(30.0), scores=np.full(p.shape[:2], 0.9))
    return b.getvalue()


def _c3d(p: np.ndarray) -> bytes | None:
    try:
        import c3d
    except ImportError:
        return None
    w = c3d.Writer(point_rate=30.0, point_units="mm")
    w.add_frames([(np.hstack([f, np.zeros((len(f), 2))]).astype(np.float32), np.array([]))
                  for f in p])
    w.set_point_labels(NAMES)
    b = io.BytesIO()
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        w.write(b)
    return b.getvalue()


VALID = {".txt": _txt(CLIP), ".csv": _csv_wide(CLIP), ".json": _json(CLIP),
         ".trc": _trc(CLIP), ".npy": _npy(CLIP), ".npz": _npz(CLIP)}
_C3D = _c3d(CLIP)
if _C3D is not None:
    VALID[".c3d"] = _C3D
TIDY = _csv_tidy(CLIP)

# ------------------------------------------------------------------ mutations
TOKENS = [b"nan", b"inf", b"-inf", b"1e400", b"1e-400", b"abc", b",", b"\t", b"\n", b"\n\n",
          b'"', b"-", b"\x00", b"\xff\xfe", b"[", b"}", b"null", b"true", b"9" * 30, b" ",
          b"#", b"1e308", b"0", b"-0", b"\r\n", b"{\"a\": [[[["]


@st.composite
def mutated(draw, content: bytes) -> bytes:
    """``content`` after 1-3 random edits: truncate, delete, insert a token, dup/drop a line."""
    data = bytearray(content)
    for _ in range(draw(st.integers(1, 3))):
        op = draw(st.sampled_from(["truncate", "delete", "insert", "dupline", "dropline",
                                   "flip"]))
        n = len(data)
        i = draw(st.integers(0, max(n - 1, 0)))
        if op == "truncate":
            data = data[:i]
        elif op == "delete":
            del data[i:i + draw(st.integers(1, 40))]
        elif op == "insert":
            data[i:i] = draw(st.sampled_from(TOKENS))
        elif op == "flip" and n:
            data[i] = draw(st.integers(0, 255))
        else:
            lines = bytes(data).split(b"\n")
            j = draw(st.integers(0, len(lines) - 1))
            if op == "dupline":
                lines.insert(j, lines[j])
            elif len(lines) > 1:
                del lines[j]
            data = bytearray(b"\n".join(lines))
    return bytes(data)


_FLOATS = st.sampled_from([0.0, 1.0, -1.0, np.nan, np.inf, -np.inf, 1e30, 1e-30, 1e300,
                           -1e300, 5e-324, 123.456])


@st.composite
def odd_arrays(draw) -> np.ndarray:
    """Arrays a user might save: wrong K, 2-D, extra dims, ints, bools, half, complex,
    all-NaN, all-zero, coincident, huge or tiny scales, a NaN frame, a 4th column."""
    kind = draw(st.sampled_from(["clip", "scaled", "fill", "shape", "dtype", "nanframe",
                                 "conf", "coincident", "offset"]))
    a = CLIP.copy()
    if kind == "scaled":
        a = a * draw(st.sampled_from([1e-30, 1e-20, 1e20, 1e30, 1e-3, 1e3]))
    elif kind == "fill":
        a = np.full_like(a, draw(_FLOATS))
    elif kind == "shape":
        shape = draw(st.sampled_from([(2, 5, 3), (17, 3), (2, 17), (2, 17, 2), (2, 17, 3, 1),
                                      (0, 17, 3), (2, 0, 3), (1, 33, 3), (3,), ()]))
        a = np.resize(a, shape) if np.prod(shape) else np.zeros(shape)
    elif kind == "dtype":
        dt = draw(st.sampled_from([np.float32, np.float16, np.int64, np.uint8, bool,
                                   np.complex64, "U3"]))
        a = a.astype(dt)
    elif kind == "nanframe":
        a[draw(st.integers(0, len(a) - 1))] = np.nan
    elif kind == "conf":
        c = np.full(a.shape[:2] + (1,), draw(_FLOATS))
        a = np.concatenate([a, c], -1)
    elif kind == "coincident":
        a[:] = a[:, :1]
    elif kind == "offset":
        a = a + draw(st.sampled_from([1e7, -1e12, 1e16]))
        a = a.astype(draw(st.sampled_from([np.float64, np.float32])))
    if draw(st.booleans()) and a.ndim == 3:
        a = a[::-1]  # negative strides
    return a


def _case():
    """(suffix, file bytes): a mutated valid file of any type, an odd array, or raw bytes."""
    suffixes = sorted(VALID)
    mutated_files = st.sampled_from(suffixes).flatmap(
        lambda s: st.tuples(st.just(s), mutated(VALID[s])))
    tidy = st.tuples(st.just(".csv"), mutated(TIDY))
    arrays = odd_arrays().map(lambda a: (".npy", _npy(a)))
    raw = st.tuples(st.sampled_from(suffixes), st.binary(max_size=64))
    valid = st.sampled_from(suffixes).map(lambda s: (s, VALID[s]))
    return st.one_of(mutated_files, tidy, arrays, raw, valid)


# ------------------------------------------------------------------ readers
@settings(max_examples=_n(400), **FAST)
@given(_case())
def test_readers_return_arrays_or_raise_value_error(case):
    suffix, content = case
    with tempfile.TemporaryDirectory() as d:
        p = Path(d) / f"fuzz{suffix}"
        p.write_bytes(content)
        for fmt in (None, "h36m17"):
            try:
                pts, meta = read_keypoints(p, fmt)
            except ValueError as e:
                msg = str(e)
                assert msg and "\n" not in msg and len(msg) < 600, msg
                assert "allow_pickle" not in msg and "Traceback" not in msg
                continue
            assert pts.ndim == 3 and pts.shape[-1] == 3 and pts.dtype == np.float64
            assert 0 not in pts.shape
            if "fps" in meta:
                assert np.isfinite(meta["fps"]) and meta["fps"] > 0


# ------------------------------------------------------------------ the CLI
def _run(argv: list[str]) -> tuple[int, str, str]:
    out, err = io.StringIO(), io.StringIO()
    with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
        try:
            code = main(argv)
        except SystemExit as e:  # argparse usage errors
            code = int(e.code or 0)
    return code, out.getvalue(), err.getvalue()


def _check_outcome(code: int, err: str, out_file: Path, folder: Path) -> None:
    assert "Traceback" not in err and "internal error" not in err, err
    assert not [p.name for p in folder.iterdir() if p.name.startswith(".")], "temp file left"
    lines = [ln for ln in err.splitlines() if ln.strip()]
    if code == 0:
        data = read_npz(out_file)
        for k in ("params", "positions", "angles", "global_rotations", "angular_velocity"):
            assert np.isfinite(data[k]).all(), f"NaN in {k}"
        return
    assert code == 1, (code, err)
    assert not out_file.exists()
    errors = [ln for ln in lines if ": error: " in ln]
    assert len(errors) == 1 and errors[0].startswith("kinepose fit: "), err
    assert all(ln.startswith("kinepose fit: ") for ln in lines), err


@settings(max_examples=_n(60), **FAST)
@given(_case())
def test_cli_ends_in_a_result_or_one_clear_line(case):
    suffix, content = case
    with tempfile.TemporaryDirectory() as d:
        folder = Path(d)
        src = folder / f"in{suffix}"
        src.write_bytes(content)
        out = folder / "out.npz"
        code, _, err = _run(["fit", str(src), "--out", str(out), "--mode", "frame",
                             "--no-scale"])
        assert src.read_bytes() == content  # the input is never touched
        _check_outcome(code, err, out, folder)


@settings(max_examples=_n(8), **FAST)
@given(_case())
def test_folder_with_a_bad_file_writes_the_good_one(case):
    suffix, content = case
    with tempfile.TemporaryDirectory() as d:
        src, dst = Path(d) / "in", Path(d) / "out"
        src.mkdir()
        (src / "good.npy").write_bytes(VALID[".npy"])
        (src / f"other{suffix}").write_bytes(content)
        dst.mkdir()
        (dst / "keep.npz").write_bytes(b"mine")
        code, out, err = _run(["fit", str(src), "--out", str(dst), "--ext", "npz",
                               "--mode", "frame", "--no-scale"])
        assert "Traceback" not in err and "internal error" not in err, err
        assert np.isfinite(read_npz(dst / "good.npz")["params"]).all()
        assert (dst / "keep.npz").read_bytes() == b"mine"
        other = dst / "other.npz"
        if code == 1:
            assert f"kinepose fit: other{suffix}: error:" in err and not other.exists()
            assert "failed: other" in out
        else:
            assert code == 0 and np.isfinite(read_npz(other)["params"]).all()
        assert not [p.name for p in dst.iterdir() if p.name.startswith(".")]
