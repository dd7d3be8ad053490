"""``kinepose view`` (:mod:`kinepose_torch.viz.viewer`, viser): the scene follows the frame
slider, the joint panel shows angles and ROM; in a real headless chromium the page loads from
127.0.0.1 only, draws the skeleton's joints where the camera projects them, and typing a
frame number into the slider's field redraws the skeleton at that frame."""

from __future__ import annotations

import math
import time

import numpy as np
import pytest
from headless_browser import Browser, find_chromium
from viz_fixtures import doc_image, shared_clip_view, synthetic_view

pytest.importorskip("viser")

from kinepose_torch.ik.options import FitOptions  # noqa: E402
from kinepose_torch.viz.viewer import MotionViewer, error_rgb  # noqa: E402

needs_browser = pytest.mark.skipif(find_chromium() is None, reason="no chromium installed")


@pytest.fixture(scope="module")
def browser():
    """One headless chromium for the module (its shader cache makes the second page quick)."""
    if find_chromium() is None:
        pytest.skip("no chromium installed")
    with Browser(width=1280, height=800, local_only=True) as b:
        yield b


def free_port() -> int:
    import socket

    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


@pytest.fixture
def viewer(skeleton64):
    views = [synthetic_view(skeleton64)]
    v = MotionViewer(views, port=free_port())
    yield v
    v.close()


def test_scene_follows_the_frame(viewer):
    view = viewer.views[0]
    for t in (0, 17, 39):
        viewer.set_frame(t)
        assert viewer.frame == t
        links, handle = viewer._bones[0]
        np.testing.assert_allclose(handle.points[:, 1], view.positions[t, [j for _, j in links]],
                                   atol=1e-5)
        np.testing.assert_allclose([h.position for h in viewer._joints[0]], view.positions[t],
                                   atol=1e-5)
    viewer.set_frame(10_000)
    assert viewer.frame == 39  # clamped
    assert "frame **39**" in viewer.time_text.content


def test_joint_panel_and_colours(viewer):
    view = viewer.views[0]
    j = view.joint_names.index("KneeR")
    text = viewer.joint_text(0, j, 5)
    assert "**KneeR**" in text and "| KneeR.y |" in text
    k = view.param_names.index("KneeR.y")
    assert f"{view.params_deg[5, k]:.1f}" in text
    assert f"[{view.lower_deg[k]:.0f}, {view.upper_deg[k]:.0f}]" in text
    viewer.select_joint(0, "KneeR")
    viewer.set_frame(7)
    assert viewer.joint_info.content == viewer.joint_text(0, j, 7)  # follows the frame
    viewer.colour_by.value = "ROM use"
    c = viewer.joint_colours(0, 5)
    assert c.shape == (len(view.joint_names), 3) and c.dtype == np.uint8
    rgb = error_rgb(np.array([0.0, 1.0, np.nan]), 0.0, 1.0)
    assert tuple(rgb[0]) == (0, 200, 40) and tuple(rgb[1]) == (255, 0, 40)
    assert tuple(rgb[2]) == (150, 150, 150)


def project(viewer, p, width, height):
    """Pinhole projection of the viewer's initial camera (Z up), pixels (x right, y down)."""
    eye, tgt = viewer.camera_position, viewer.camera_look_at
    f = (tgt - eye) / np.linalg.norm(tgt - eye)
    r = np.cross(f, [0.0, 0.0, 1.0])
    r /= np.linalg.norm(r)
    u = np.cross(r, f)
    q = p - eye
    focal = 0.5 * height / math.tan(viewer.camera_fov / 2)
    z = q @ f
    return np.stack([width / 2 + focal * (q @ r) / z, height / 2 - focal * (q @ u) / z], -1)


def dark_near(img, xy, radius=7, level=90):
    """A dark (joint sphere, plain colouring) pixel within ``radius`` of ``xy``."""
    h, w = img.shape[:2]
    x, y = int(round(xy[0])), int(round(xy[1]))
    patch = img[max(0, y - radius):min(h, y + radius + 1),
                max(0, x - radius):min(w, x + radius + 1)].astype(int)
    return bool(patch.size and (patch.max(-1) < level).any())


def coloured_near(img, xy, radius=7):
    """A dark or saturated (skeleton, any colouring) pixel within ``radius`` of ``xy``."""
    h, w = img.shape[:2]
    x, y = int(round(xy[0])), int(round(xy[1]))
    patch = img[max(0, y - radius):min(h, y + radius + 1),
                max(0, x - radius):min(w, x + radius + 1)].astype(int)
    return bool(patch.size and ((patch.max(-1) < 90)
                                | (patch.max(-1) - patch.min(-1) > 80)).any())


def scene_canvas(browser) -> list[float]:
    """``[left, top, width, height]`` of the 3D canvas, once it fills most of the window."""
    return browser.wait_for(
        "(() => { const c = Array.from(document.querySelectorAll('canvas')).map(e => "
        "e.getBoundingClientRect()).sort((a, b) => b.width * b.height - a.width * a.height)[0];"
        " return c && c.width > 0.6 * window.innerWidth ? [c.left, c.top, c.width, c.height]"
        " : null; })()", timeout=60)


def wait_for_joints(browser, viewer, frame, box, timeout=60.0, shot_path=None, test=dark_near):
    """Screenshot until every joint of ``frame`` is drawn (``test``: dark sphere pixels) where
    the camera projects it; returns the last screenshot, the projections and the hits."""
    xy = project(viewer, viewer.views[0].positions[frame] + viewer.offset(0), box[2], box[3])
    xy = xy + np.array(box[:2])
    deadline = time.monotonic() + timeout
    while True:
        img = browser.screenshot(shot_path)
        hits = [test(img, p) for p in xy]
        if all(hits) or time.monotonic() > deadline:
            return img, xy, hits
        time.sleep(0.5)


@pytest.mark.slow
def test_viewer_page_draws_and_slider_moves(viewer, browser):
    view = viewer.views[0]
    viewer.show_keypoints.value = False  # they sit on the joints here (keypoints = FK)
    b = browser
    if True:
        b.goto(viewer.url)
        box = scene_canvas(b)
        img, xy, hits = wait_for_joints(b, viewer, 0, box)
        assert all(hits), [view.joint_names[j] for j, h in enumerate(hits) if not h]
        assert all(u.startswith(("http://127.0.0.1", "ws://127.0.0.1", "data:", "blob:", "about:"))
                   for u in b.requests), [u[:80] for u in b.requests]
        # a user types 30 into the frame slider's number field and presses Enter
        field = "document.querySelectorAll('input.mantine-NumberInput-input')[0]"
        b.eval(f"{field}.focus(); {field}.select(); true")
        b.type_text("30")
        b.key("Enter", "Enter", 13)
        deadline = time.monotonic() + 20
        while viewer.frame != 30 and time.monotonic() < deadline:
            time.sleep(0.1)
        assert viewer.frame == 30
        img30, xy30, hits30 = wait_for_joints(b, viewer, 30, box)
        assert all(hits30), [view.joint_names[j] for j, h in enumerate(hits30) if not h]
        # joints that moved far: no longer drawn where they were at frame 0
        moved = [j for j in range(len(xy)) if np.linalg.norm(xy[j] - xy30).min() > 25
                 and np.linalg.norm(xy[j] - xy30[j]) > 25]
        assert moved
        assert sum(dark_near(img30, xy[j], radius=3) for j in moved) <= len(moved) // 3


@pytest.mark.slow
def test_viewer_of_the_shared_clip(tmp_path, browser):
    """Default vs the paper's temporal weighting side by side (the README's screenshot)."""
    a = shared_clip_view(150)
    b_ = shared_clip_view(150, FitOptions(temporal="paper"))
    a.name, b_.name = "default (adaptive)", "temporal=paper"
    v = MotionViewer([a, b_], port=free_port())
    try:
        v.set_frame(100)
        v.colour_by.value = "link error"
        v.select_joint(0, "KneeR")
        assert "**KneeR**" in v.joint_info.content and "KneeR.y" in v.joint_info.content
        br = browser
        br.goto(v.url)
        box = scene_canvas(br)
        img, xy, hits = wait_for_joints(br, v, 100, box, test=coloured_near)
        assert all(hits), [a.joint_names[j] for j, h in enumerate(hits) if not h]
        br.eval("document.querySelectorAll('.mantine-Notification-root button')"
                ".forEach(b => b.click()); true")  # "software WebGL" notice of headless
        time.sleep(1.5)  # the scene's fade-in ends
        br.screenshot(doc_image(tmp_path, "viewer.png"))
    finally:
        v.close()
