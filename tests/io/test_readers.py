"""Keypoint readers: every file type on small generated data, malformed files, round trips."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from kinepose_torch.io.readers import read_keypoints
from kinepose_torch.keypoints.formats import load_keypoint_format

DATA = Path(__file__).resolve().parents[3] / "shared" / "data"
H36M = load_keypoint_format("h36m17")


def _g(v: float) -> str:
    return f"{v:.17g}"


@pytest.fixture
def pts() -> np.ndarray:
    return np.random.default_rng(0).normal(size=(4, 17, 3)) * 100.0


def test_npy_shapes(tmp_path, pts):
    np.save(tmp_path / "a.npy", pts)
    got, meta = read_keypoints(tmp_path / "a.npy", "h36m17")
    np.testing.assert_array_equal(got, pts)
    assert meta["reader"] == "npy" and meta["keypoint_names"] == list(H36M.keypoints)
    np.save(tmp_path / "one.npy", pts[0])
    assert read_keypoints(tmp_path / "one.npy")[0].shape == (1, 17, 3)
    c = np.concatenate([pts, np.full((4, 17, 1), 0.5)], -1)
    np.save(tmp_path / "c.npy", c)
    got, meta = read_keypoints(tmp_path / "c.npy")
    np.testing.assert_array_equal(got, pts)
    np.testing.assert_array_equal(meta["confidence"], np.full((4, 17), 0.5))


def test_npy_bad_shape_and_count(tmp_path, pts):
    np.save(tmp_path / "bad.npy", np.zeros((4, 17)))
    with pytest.raises(ValueError, match=r"bad\.npy.*\(T, K, 3\)"):
        read_keypoints(tmp_path / "bad.npy")
    np.save(tmp_path / "a.npy", pts)
    with pytest.raises(ValueError, match="33"):
        read_keypoints(tmp_path / "a.npy", "mediapipe33")


def test_npz_auto_key_and_confidence(tmp_path, pts):
    conf = np.random.default_rng(1).uniform(size=(4, 17))
    np.savez(tmp_path / "a.npz", positions_3d=pts, scores=conf, fps=np.array(50.0))
    got, meta = read_keypoints(tmp_path / "a.npz")
    np.testing.assert_array_equal(got, pts)
    np.testing.assert_array_equal(meta["confidence"], conf)
    assert meta["key"] == "positions_3d" and meta["fps"] == 50.0
    np.savez(tmp_path / "b.npz", first=pts, second=pts * 2)
    with pytest.raises(ValueError, match="key="):
        read_keypoints(tmp_path / "b.npz")
    np.testing.assert_array_equal(read_keypoints(tmp_path / "b.npz", key="second")[0], pts * 2)
    with pytest.raises(ValueError, match="'third' not found"):
        read_keypoints(tmp_path / "b.npz", key="third")


def test_text_format_with_and_without_blank_lines(tmp_path, pts):
    flat = "\n".join(" ".join(f"{v:.17g}" for v in p) for p in pts.reshape(-1, 3))
    (tmp_path / "a.txt").write_text(flat + "\n")
    np.testing.assert_allclose(read_keypoints(tmp_path / "a.txt")[0], pts)
    blocks = "\n\n".join("\n".join(" ".join(f"{v:.17g}" for v in p) for p in f) for f in pts)
    (tmp_path / "b.txt").write_text("# header comment\n\n" + blocks + "\n\n")
    got, meta = read_keypoints(tmp_path / "b.txt", "h36m17")
    np.testing.assert_allclose(got, pts)
    assert meta["reader"] == "txt"


def test_text_format_errors(tmp_path, pts):
    lines = [" ".join(map(str, p)) for p in pts.reshape(-1, 3)]
    bad = lines.copy()
    bad[20] = "1.0 2.0"
    (tmp_path / "a.txt").write_text("\n".join(bad))
    with pytest.raises(ValueError, match=r"a\.txt:21: expected 3 numbers"):
        read_keypoints(tmp_path / "a.txt")
    bad = lines.copy()
    bad[5] = "1.0 abc 3"
    (tmp_path / "b.txt").write_text("\n".join(bad))
    with pytest.raises(ValueError, match=r"b\.txt:6: not a number: 'abc'"):
        read_keypoints(tmp_path / "b.txt")
    (tmp_path / "c.txt").write_text("\n".join(lines[:17]) + "\n\n" + "\n".join(lines[17:33]))
    with pytest.raises(ValueError, match=r"c\.txt:19: the frame starting here has 16 lines"):
        read_keypoints(tmp_path / "c.txt")
    (tmp_path / "d.txt").write_text("\n".join(lines[:20]))
    with pytest.raises(ValueError, match="not a multiple of 17"):
        read_keypoints(tmp_path / "d.txt")


def test_csv_tidy(tmp_path, pts):
    rows = ["frame,keypoint,x,y,z,confidence"]
    for t in range(4):
        for k, n in enumerate(H36M.keypoints[::-1]):  # rows in another order than the format
            kk = H36M.keypoints.index(n)
            xyz = ",".join(f"{v:.17g}" for v in pts[t, kk])
            rows.append(f"{t},{n},{xyz},{k / 20}")
    (tmp_path / "t.csv").write_text("\n".join(rows) + "\n")
    got, meta = read_keypoints(tmp_path / "t.csv", "h36m17")
    np.testing.assert_array_equal(got, pts)
    assert meta["layout"] == "tidy" and meta["confidence"].shape == (4, 17)
    assert meta["confidence"][0, 0] == pytest.approx(16 / 20)  # Hip was written last
    raw, meta2 = read_keypoints(tmp_path / "t.csv")
    assert meta2["keypoint_names"][0] == "RWrist" and raw.shape == (4, 17, 3)
    (tmp_path / "bad.csv").write_text("frame,keypoint,x,y,z\n0,Hip,1,2,3\n0.5,RHip,1,2,3\n")
    with pytest.raises(ValueError, match=r"bad\.csv:3: column 'frame' must be an integer"):
        read_keypoints(tmp_path / "bad.csv")


def test_csv_wide_and_headerless(tmp_path, pts):
    head = ["frame", "time"] + [f"{n}_{a}" for n in H36M.keypoints for a in "xyz"]
    rows = [",".join(head)] + [",".join([str(t), str(t / 50)] + [_g(v) for v in pts[t].ravel()])
                               for t in range(4)]
    (tmp_path / "w.csv").write_text("\n".join(rows))
    got, meta = read_keypoints(tmp_path / "w.csv", "h36m17")
    np.testing.assert_array_equal(got, pts)
    assert meta["layout"] == "wide"
    np.testing.assert_allclose(meta["time"], np.arange(4) / 50)
    rows[3] = rows[3].replace(f"{pts[2, 0, 0]:.17g}", "oops", 1)
    (tmp_path / "w2.csv").write_text("\n".join(rows))
    with pytest.raises(ValueError, match=r"w2\.csv:4: not a number"):
        read_keypoints(tmp_path / "w2.csv")
    (tmp_path / "h.csv").write_text("\n".join(",".join(_g(v) for v in f.ravel()) for f in pts))
    got, meta = read_keypoints(tmp_path / "h.csv")
    np.testing.assert_array_equal(got, pts)
    assert meta["keypoint_names"] is None
    (tmp_path / "h2.csv").write_text("1,2,3,4\n")
    with pytest.raises(ValueError, match=r"h2\.csv:1: 4 columns"):
        read_keypoints(tmp_path / "h2.csv")
    (tmp_path / "n.csv").write_text("a,b,c\n1,2,3\n")
    with pytest.raises(ValueError, match="neither tidy"):
        read_keypoints(tmp_path / "n.csv")


def test_json_mediapipe_style(tmp_path):
    rng = np.random.default_rng(2)
    p = rng.normal(size=(3, 33, 3))
    frames = [{"pose_world_landmarks": [{"x": a, "y": b, "z": c, "visibility": 0.9}
                                        for a, b, c in f]} for f in p.tolist()]
    frames.insert(1, {"pose_world_landmarks": []})  # no detection in that frame
    (tmp_path / "m.json").write_text(json.dumps({"fps": 30, "frames": frames}))
    got, meta = read_keypoints(tmp_path / "m.json", "mediapipe33")
    assert got.shape == (4, 33, 3) and np.isnan(got[1]).all()
    np.testing.assert_allclose(got[[0, 2, 3]], p)
    assert meta["fps"] == 30.0 and np.nanmax(meta["confidence"]) == pytest.approx(0.9)
    (tmp_path / "l.json").write_text(json.dumps([f.tolist() for f in p]))
    np.testing.assert_allclose(read_keypoints(tmp_path / "l.json")[0], p)
    frames[2]["pose_world_landmarks"][5].pop("z")
    (tmp_path / "bad.json").write_text(json.dumps(frames))
    with pytest.raises(ValueError, match=r"bad\.json: \[2\]\.pose_world_landmarks\[5\]: .*'z'"):
        read_keypoints(tmp_path / "bad.json")
    (tmp_path / "broken.json").write_text('[\n  [1, 2,\n')
    with pytest.raises(ValueError, match=r"broken\.json:\d+: not valid JSON"):
        read_keypoints(tmp_path / "broken.json")


def _write_trc(path: Path, pts: np.ndarray, names, fps=50.0, units="mm", drop=None):
    t, n = pts.shape[:2]
    lines = [f"PathFileType\t4\t(X/Y/Z)\t{path.name}",
             "DataRate\tCameraRate\tNumFrames\tNumMarkers\tUnits\tOrigDataRate\t"
             "OrigDataStartFrame\tOrigNumFrames",
             f"{fps}\t{fps}\t{t}\t{n}\t{units}\t{fps}\t1\t{t}",
             "Frame#\tTime\t" + "\t\t\t".join(names) + "\t\t",
             "\t\t" + "\t".join(f"{a}{i + 1}" for i in range(n) for a in "XYZ"), ""]
    for f in range(t):
        vals = [f"{v:.17g}" for v in pts[f].ravel()]
        if drop is not None and f == drop[0]:
            vals[3 * drop[1]:3 * drop[1] + 3] = ["", "", ""]
        lines.append("\t".join([str(f + 1), repr(f / fps)] + vals))
    path.write_text("\n".join(lines) + "\n")


def test_trc_round_trip_and_reorder(tmp_path, pts):
    names = list(H36M.keypoints[::-1])
    _write_trc(tmp_path / "a.trc", pts[:, ::-1], names, drop=(2, 3))
    got, meta = read_keypoints(tmp_path / "a.trc", "h36m17")
    expect = pts.copy()
    expect[2, H36M.keypoints.index(names[3])] = np.nan
    np.testing.assert_array_equal(got, expect)
    assert meta["fps"] == 50.0 and meta["units"] == "mm" and meta["time"][1] == 0.02
    with pytest.raises(ValueError, match="lacks keypoints of format 'mediapipe33'"):
        read_keypoints(tmp_path / "a.trc", "mediapipe33")
    other = names.copy()
    other[0] = "Pelvis"
    _write_trc(tmp_path / "b.trc", pts, other)
    with pytest.raises(ValueError, match=r"lacks keypoints of format 'h36m17': \['RWrist'\]"):
        read_keypoints(tmp_path / "b.trc", "h36m17")
    coco = load_keypoint_format("coco17")
    got, meta = read_keypoints(tmp_path / "a.trc", coco)  # no shared names, same K: in order
    assert meta["keypoint_names"] == list(coco.keypoints)
    assert meta["file_keypoint_names"] == names


def test_trc_malformed(tmp_path, pts):
    _write_trc(tmp_path / "a.trc", pts, list(H36M.keypoints))
    lines = (tmp_path / "a.trc").read_text().splitlines()
    lines[8] = lines[8].replace("\t", "\tx", 3)
    (tmp_path / "b.trc").write_text("\n".join(lines))
    with pytest.raises(ValueError, match=r"b\.trc:9: not a number"):
        read_keypoints(tmp_path / "b.trc")
    lines = (tmp_path / "a.trc").read_text().splitlines()
    lines[2] = lines[2].replace("\t17\t", "\t16\t")
    (tmp_path / "c.trc").write_text("\n".join(lines))
    with pytest.raises(ValueError, match=r"c\.trc:4: 17 marker names, NumMarkers says 16"):
        read_keypoints(tmp_path / "c.trc")
    (tmp_path / "d.trc").write_text("hello\n1\n2\n3\n4\n")
    with pytest.raises(ValueError, match=r"d\.trc:1: not a TRC file"):
        read_keypoints(tmp_path / "d.trc")


def test_c3d_round_trip(tmp_path, pts):
    c3d = pytest.importorskip("c3d")
    import warnings
    w = c3d.Writer(point_rate=100.0, point_units="mm")
    frames = []
    for f in range(4):
        p = np.zeros((17, 5), np.float32)
        p[:, :3] = pts[f]
        if f == 1:
            p[4, 3] = -1.0  # invalid marker
        frames.append((p, np.array([])))
    w.add_frames(frames)
    w.set_point_labels(list(H36M.keypoints))
    with open(tmp_path / "a.c3d", "wb") as fh, warnings.catch_warnings():
        warnings.simplefilter("ignore")
        w.write(fh)
    got, meta = read_keypoints(tmp_path / "a.c3d", "h36m17")
    assert meta["fps"] == 100.0 and meta["units"] == "mm"
    assert np.isnan(got[1, 4]).all() and np.isfinite(got[0]).all()
    mask = np.isfinite(got)
    np.testing.assert_allclose(got[mask], pts.astype(np.float32)[mask], rtol=1e-6)
    (tmp_path / "bad.c3d").write_bytes(b"\x00" * 100)
    with pytest.raises(ValueError, match=r"bad\.c3d"):
        read_keypoints(tmp_path / "bad.c3d")


def test_unknown_suffix_and_missing_file(tmp_path, pts):
    (tmp_path / "a.xyz").write_text("1 2 3\n")
    with pytest.raises(ValueError, match="unknown keypoint file type '.xyz'"):
        read_keypoints(tmp_path / "a.xyz")
    got, meta = read_keypoints(tmp_path / "a.xyz", kind="txt", num_keypoints=1)
    assert got.shape == (1, 1, 3) and meta["reader"] == "txt"
    with pytest.raises(ValueError, match="file not found"):
        read_keypoints(tmp_path / "nope.npy")


def test_real_videopose3d_file():
    path = DATA / "videopose3d_h36m17.npy"
    if not path.is_file():
        pytest.skip(f"{path} absent")
    got, meta = read_keypoints(path, "h36m17")
    assert got.shape == (900, 17, 3) and np.isfinite(got).all()
    assert meta["format"] == "h36m17"


# ---------------------------------------------------------------- fuzz-campaign regressions
def test_npy_npz_that_numpy_cannot_load_are_one_clear_error(tmp_path, pts):
    cases = {
        "empty.npy": b"",
        "empty.npz": b"",
        "trunc.npy": b"\x93NUMPY\x01\x00v\x00{'descr': '<f8'",
        "corrupt.npz": b"PK\x03\x04\x14\x00garbage",
    }
    for name, content in cases.items():
        (tmp_path / name).write_bytes(content)
    np.save(tmp_path / "objects.npy", np.array([{"x": 1}] * 3, dtype=object), allow_pickle=True)
    np.savez(tmp_path / "objects.npz", keypoints=np.array([None, 1], dtype=object))
    np.save(tmp_path / "arr.npz.npy", pts)
    (tmp_path / "arr.npz").write_bytes((tmp_path / "arr.npz.npy").read_bytes())
    np.savez(tmp_path / "zip.npz", keypoints=pts)
    (tmp_path / "zip.npy").write_bytes((tmp_path / "zip.npz").read_bytes())
    for name in list(cases) + ["objects.npy", "objects.npz", "arr.npz", "zip.npy"]:
        with pytest.raises(ValueError, match=name.replace(".", r"\.")) as e:
            read_keypoints(tmp_path / name)
        assert "\n" not in str(e.value)
    with pytest.raises(ValueError, match="never unpickled"):
        read_keypoints(tmp_path / "objects.npy")


@pytest.mark.parametrize(("arr", "match"), [
    (np.zeros((2, 17, 3), complex), "complex"),
    (np.zeros((2, 17, 3), bool), "dtype bool"),
    (np.zeros((0, 17, 3)), "empty"),
    (np.zeros((2, 0, 3)), "empty"),
    (np.zeros((2, 17, 3, 1)), r"\(T, K, 3\)"),
    (np.array(["a", "b", "c"]), "numeric"),
])
def test_npy_odd_arrays(tmp_path, arr, match):
    np.save(tmp_path / "a.npy", arr)
    with pytest.raises(ValueError, match=match):
        read_keypoints(tmp_path / "a.npy")


def test_npy_float16_int_and_negative_strides(tmp_path, pts):
    np.save(tmp_path / "h.npy", pts.astype(np.float16))
    got = read_keypoints(tmp_path / "h.npy")[0]
    assert got.dtype == np.float64 and np.allclose(got, pts, rtol=1e-2, atol=0.1)
    np.save(tmp_path / "i.npy", pts.astype(np.int32))
    assert read_keypoints(tmp_path / "i.npy")[0].dtype == np.float64
    np.save(tmp_path / "r.npy", pts[::-1])
    np.testing.assert_array_equal(read_keypoints(tmp_path / "r.npy")[0], pts[::-1])


def test_npz_bad_fps_and_names(tmp_path, pts):
    for fps in (0.0, -3.0, np.nan, True, "fast"):
        np.savez(tmp_path / "a.npz", keypoints=pts, fps=np.array(fps))
        with pytest.raises(ValueError, match="fps"):
            read_keypoints(tmp_path / "a.npz")
    np.savez(tmp_path / "b.npz", keypoints=pts, keypoint_names=np.array(["a", "b"]))
    with pytest.raises(ValueError, match="2 names for 17 keypoints"):
        read_keypoints(tmp_path / "b.npz")


def test_text_files_that_are_not_utf8(tmp_path):
    for suffix in (".txt", ".csv", ".json", ".trc"):
        p = tmp_path / f"bin{suffix}"
        p.write_bytes(b"1 2 3\n\xff\xfe\x00\x81 binary")
        with pytest.raises(ValueError, match="not UTF-8"):
            read_keypoints(p)
    bom = tmp_path / "bom.txt"
    bom.write_bytes(b"\xef\xbb\xbf1 2 3\n")
    assert read_keypoints(bom, num_keypoints=1)[0].shape == (1, 1, 3)


@pytest.mark.parametrize(("text", "match"), [
    ("[" * 100_000 + "]" * 100_000, "nested too deeply"),
    ('{"fps": null, "frames": [[[1, 2, 3]]]}', "key 'fps' is null"),
    ('{"fps": true, "frames": [[[1, 2, 3]]]}', "frame rate"),
    ('{"fps": 0, "frames": [[[1, 2, 3]]]}', "frame rate"),
    ('{"fps": "50", "frames": [[[1, 2, 3]]]}', "frame rate"),
    ('{"fps": 1e999, "frames": [[[1, 2, 3]]]}', "frame rate"),
    ('[[[1, 2, ' + "9" * 400 + ']]]', "non-numeric"),
    ('[[[1, 2, ' + "9" * 5000 + ']]]', "JSON"),
    ('[[[1, 2, true]]]', "non-numeric"),
    ('[[["1", 2, 3]]]', "non-numeric"),
    ('"just a string"', "list of frames"),
    ('{"frames": {"a": 1}}', "list of frames"),
])
def test_odd_json(tmp_path, text, match):
    p = tmp_path / "a.json"
    p.write_text(text)
    if match is None:
        got, meta = read_keypoints(p)
        assert got.shape == (1, 1, 3) and "fps" not in meta
        return
    with pytest.raises(ValueError, match=match) as e:
        read_keypoints(p)
    assert len(str(e.value)) < 300


def test_trc_bad_header_values(tmp_path, pts):
    _write_trc(tmp_path / "a.trc", pts, list(H36M.keypoints))
    good = (tmp_path / "a.trc").read_text().splitlines()
    for value, match in (("inf", "NumMarkers"), ("nan", "NumMarkers"), ("-2", "NumMarkers"),
                         ("1.5", "NumMarkers")):
        lines = good.copy()
        lines[2] = lines[2].replace("\t17\t", f"\t{value}\t")
        (tmp_path / "b.trc").write_text("\n".join(lines))
        with pytest.raises(ValueError, match=match):
            read_keypoints(tmp_path / "b.trc")
    lines = good.copy()
    lines[2] = "0\t" + lines[2].split("\t", 1)[1]  # DataRate 0
    (tmp_path / "c.trc").write_text("\n".join(lines))
    with pytest.raises(ValueError, match="DataRate"):
        read_keypoints(tmp_path / "c.trc")


def test_csv_field_limit_duplicates_and_time(tmp_path, pts):
    p = tmp_path / "big.csv"
    p.write_text("x,y,z\n" + "1" * 200_000 + ",2,3\n")
    with pytest.raises(ValueError, match=r"big\.csv"):
        read_keypoints(p)
    rows = ["frame,time,keypoint,x,y,z"] + [
        f"{f},{f / 25},{n},{pts[f, k, 0]},{pts[f, k, 1]},{pts[f, k, 2]}"
        for f in range(4) for k, n in enumerate(H36M.keypoints)]
    (tmp_path / "t.csv").write_text("\n".join(rows) + "\n")
    got, meta = read_keypoints(tmp_path / "t.csv", "h36m17")
    np.testing.assert_allclose(meta["time"], np.arange(4) / 25)
    (tmp_path / "d.csv").write_text("\n".join(rows + [rows[3]]) + "\n")
    with pytest.raises(ValueError, match=r"d\.csv:70: frame 0 keypoint 'RKnee' repeats line 4"):
        read_keypoints(tmp_path / "d.csv")


def test_c3d_without_units(tmp_path, pts, monkeypatch):
    c3d = pytest.importorskip("c3d")
    import warnings
    w = c3d.Writer(point_rate=60.0, point_units="mm")
    w.add_frames([(np.hstack([pts[f], np.zeros((17, 2))]).astype(np.float32), np.array([]))
                  for f in range(4)])
    w.set_point_labels(list(H36M.keypoints))
    with open(tmp_path / "a.c3d", "wb") as fh, warnings.catch_warnings():
        warnings.simplefilter("ignore")
        w.write(fh)
    real = c3d.Reader.get
    monkeypatch.setattr(c3d.Reader, "get", lambda self, key, *a: None if key == "POINT:UNITS"
                        else real(self, key, *a))
    got, meta = read_keypoints(tmp_path / "a.c3d", "h36m17")
    assert "units" not in meta and meta["fps"] == 60.0 and got.shape == (4, 17, 3)


def test_markers_that_are_not_joint_centres_get_a_mapping_hint(tmp_path, pts):
    markers = [f"M{i}" for i in range(17)]
    markers[0] = "Hip"  # shares a name, so the file's names are used
    _write_trc(tmp_path / "m.trc", pts, markers)
    with pytest.raises(ValueError, match=r"markers are not joint centres.*--format my\.yaml"):
        read_keypoints(tmp_path / "m.trc", "h36m17")


@pytest.mark.parametrize("fps", [30.0, 29.97, 60.0, 25.0, 120.0])
def test_frame_rate_from_a_rounded_time_column_is_exact(fps):
    from kinepose_torch.io.text_readers import fps_from_time

    t = np.round(np.arange(600) / fps, 5)  # written with 5 decimals: 0.03333, 0.06667, ...
    got = fps_from_time(t)
    assert got == pytest.approx(fps, rel=1e-4)
    assert abs(1 / got - 1 / fps) * 600 < 1e-5  # no drift over the clip
    assert fps_from_time(np.arange(50) * 0.0123) == pytest.approx(1 / 0.0123, rel=1e-12)
    assert fps_from_time(np.array([0.0, 0.1, 0.1])) is None


def test_csv_time_column_30fps_gives_exact_frame_time(tmp_path):
    k = load_keypoint_format("h36m17").keypoints
    p = tmp_path / "walk.csv"
    rows = [",".join(["time"] + [f"{n}_{a}" for n in k for a in "xyz"])]
    rng = np.random.default_rng(0)
    for f in range(90):
        rows.append(",".join([f"{f / 30:.5f}"] + [f"{v:.4f}" for v in rng.normal(size=51)]))
    p.write_text("\n".join(rows) + "\n")
    from kinepose_torch.io.text_readers import fps_from_time

    _, meta = read_keypoints(p, "h36m17")
    assert fps_from_time(meta["time"]) == 30.0


def test_json_null_fps_is_refused(tmp_path):
    p = tmp_path / "mp.json"
    p.write_text(json.dumps({"fps": None, "frames": [[[0.0, 0.0, 0.0]] * 17]}))
    with pytest.raises(ValueError, match="key 'fps' is null"):
        read_keypoints(p)
