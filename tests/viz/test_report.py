"""``kinepose report``'s page (:mod:`kinepose_torch.viz.report`): the data it embeds, the
quality figures, and the page itself in a real headless chromium, opened from ``file://``
with the network off: it draws every curve and the skeleton where the data put it."""

from __future__ import annotations

import base64
import json
import math
import re

import numpy as np
import pytest
from headless_browser import Browser, colour_near, find_chromium, hex_rgb
from viz_fixtures import doc_image, shared_clip_view, synthetic_view

from kinepose_torch.viz.motion_data import quality_figures
from kinepose_torch.viz.report import (
    COLOURS,
    default_camera,
    encode_array,
    report_html,
    write_report,
)

needs_browser = pytest.mark.skipif(find_chromium() is None, reason="no chromium installed")


def decode(a):
    raw = np.frombuffer(base64.b64decode(a["b64"]), dtype="<i4" if a["int32"] else "<i2")
    nan = np.iinfo(raw.dtype).min
    return np.where(raw == nan, np.nan, raw * a["step"]).reshape(a["shape"])


def test_encode_array_round_trip():
    x = np.array([[0.0, 1.2345, -3.2], [np.nan, 30.0, 1e-4]])
    np.testing.assert_allclose(decode(encode_array(x, 1e-3)), x, atol=5e-4)
    big = encode_array(np.array([1e3, -2.0]), 1e-3)  # 1e6 steps: int32
    assert big["int32"] and decode(big)[0] == pytest.approx(1e3)
    assert encode_array(None, 1.0) is None


def test_quality_figures_of_an_exact_fit(skeleton64):
    view = synthetic_view(skeleton64)
    q = quality_figures(view)
    assert q["frames"] == 40 and q["duration_s"] == pytest.approx(40 / 30)
    assert q["link_error_deg"]["max"] < 1e-6  # keypoints are the joints themselves
    assert set(q["joint_error_deg"]) <= set(skeleton64.joint_names)
    assert q["jitter_mm"] > 0
    use = view.rom_use[np.isfinite(view.rom_use)]
    assert use.min() >= 0 and use.max() <= 1
    on = q["rom_on_bound"]  # the clamp put some DOFs on their bounds
    assert on and all(0 < f <= 1 for f in on.values())


def test_page_is_self_contained(tmp_path, skeleton64):
    view = synthetic_view(skeleton64)
    text = report_html(view)
    assert not re.search(r"(src|href)\s*=\s*[\"']?(https?:)?//", text)
    assert "http://" not in text.replace("http://www.w3.org/2000/svg", "")
    assert "https://" not in text
    data = json.loads(re.search(r'<script id="kp-data" type="application/json">(.*?)</script>',
                                text, re.S).group(1))
    np.testing.assert_allclose(decode(data["positions"]), view.positions, atol=5.1e-4)
    assert data["param_names"] == view.param_names
    size = write_report(tmp_path / "r.html", view)
    assert size == (tmp_path / "r.html").stat().st_size
    with pytest.raises(FileExistsError):
        write_report(tmp_path / "r.html", view)
    with pytest.raises(ValueError, match="html"):
        write_report(tmp_path / "r.pdf", view)


def project(camera, p, width, height):
    """Our own pinhole projection of the report's camera (independent of report.js)."""
    az, el = math.radians(camera["azimuth"]), math.radians(camera["elevation"])
    d = np.array([math.cos(el) * math.cos(az), math.cos(el) * math.sin(az), math.sin(el)])
    tgt = np.array(camera["target"], dtype=float)
    if camera["follow"]:
        tgt[:2] = p[0, :2]
    eye = tgt + camera["distance"] * d
    f = -d
    r = np.array([f[1], -f[0], 0.0])
    r /= np.linalg.norm(r)
    u = np.cross(r, f)
    q = p - eye
    focal = 0.5 * height / math.tan(math.radians(camera["fov"]) / 2)
    z = q @ f
    return np.stack([width / 2 + focal * (q @ r) / z, height / 2 - focal * (q @ u) / z], -1)


def check_skeleton_drawn(browser, view, frame, shot):
    box = browser.eval("(() => { const b = document.getElementById('view3d')"
                       ".getBoundingClientRect(); return [b.left, b.top, b.width, b.height]; })()")
    cam = default_camera(view)
    ours = project(cam, view.positions[frame], 640, 480)
    js = np.array(browser.eval(f"window.kinepose.projectedJoints({frame})"))
    np.testing.assert_allclose(js, ours, atol=0.5)  # the page draws the data's joints
    dark = (0x22, 0x22, 0x22)
    hits = [colour_near(shot, (box[0] + 1 + x, box[1] + 1 + y), dark, radius=5, tol=30)
            for x, y in ours]
    assert all(hits), [view.joint_names[j] for j, h in enumerate(hits) if not h]
    return ours


@needs_browser
def test_report_in_chromium_offline(tmp_path, skeleton64):
    view = synthetic_view(skeleton64)
    f = tmp_path / "report.html"
    write_report(f, view)
    with Browser(width=1300, height=1000, offline=True) as b:
        b.goto(f.as_uri())
        b.wait_for("document.body && document.body.getAttribute('data-ready') === '1'")
        assert not b.console_errors, b.console_errors
        assert all(u.startswith(("file:", "data:", "about:")) for u in b.requests), b.requests
        assert b.eval("window.kinepose.curves()") == len(view.param_names) + 1
        # the ROM bands: one shaded rectangle per bounded DOF
        bounded = int(np.isfinite(view.lower_deg).sum())
        assert b.eval("document.querySelectorAll('#angles rect.rom').length") == bounded
        shots = {}
        for frame in (0, 30):
            b.eval(f"window.kinepose.setFrame({frame})")
            assert b.eval("document.getElementById('frame').value") == str(frame)
            shots[frame] = b.screenshot()
            check_skeleton_drawn(b, view, frame, shots[frame])
        side = hex_rgb(COLOURS["L"])
        assert any(colour_near(shots[0], (x, y), side, radius=0, tol=10)
                   for y in range(0, 500, 2) for x in range(0, 700, 2))
        assert not np.array_equal(shots[0], shots[30])  # the motion moved the drawing
        # a user focuses the slider and presses End, then Left: the last frame but one
        b.eval("document.getElementById('frame').focus(); true")
        b.key("End", "End", 35)
        b.key("ArrowLeft", "ArrowLeft", 37)
        last = view.num_frames - 2
        assert b.eval("window.kinepose.frame()") == last
        check_skeleton_drawn(b, view, last, b.screenshot())


@needs_browser
def test_report_of_the_shared_clip(tmp_path):
    view = shared_clip_view(150)
    f = tmp_path / "report.html"
    write_report(f, view)
    with Browser(width=1300, height=1000, offline=True) as b:
        b.goto(f.as_uri())
        b.wait_for("document.body && document.body.getAttribute('data-ready') === '1'")
        assert not b.console_errors, b.console_errors
        b.eval("window.kinepose.setFrame(100)")
        shot = b.screenshot(doc_image(tmp_path, "report.png"))
        check_skeleton_drawn(b, view, 100, shot)
        assert b.eval("window.kinepose.curves()") == len(view.param_names) + 1
