"""``kinepose view`` / :func:`view`: the fit in the browser, served locally by viser.

viser (``pip install "kinepose_torch[viewer]"``, imported only here) serves its bundled web
client from this machine; nothing is fetched from elsewhere (the share button, viser's
only online feature, is hidden). The page shows every motion side by side (each shifted
sideways by ``spacing``): the fitted skeleton (links by body side, joints as spheres), its
keypoints (green) and a name label; a frame slider, play/pause and speed; joints coloured
plainly, by link error or by ROM use; clicking a joint lists its angles, ROM and use at the
current frame.

Why viser and not rerun: see docs/viewer.md (measured there: wheel and install size, start-up
time, and that rerun's viewer cannot run our Python callbacks on a click).
"""

from __future__ import annotations

import threading
import time
from collections.abc import Sequence
from typing import Any

import numpy as np

from ..keypoints.sides import body_side
from .motion_data import MotionView, motion_view_from_result

__all__ = ["MotionViewer", "view", "ERROR_COLOURS", "SIDE_RGB", "KEYPOINT_RGB", "JOINT_RGB"]

SIDE_RGB = {"L": (31, 119, 180), "R": (214, 39, 40), "C": (85, 85, 85)}
"""Skeleton link colours by body side (as the report's)."""
KEYPOINT_RGB = (44, 160, 44)
JOINT_RGB = (30, 30, 30)
ERROR_COLOURS = ("plain", "link error", "ROM use")


def error_rgb(x: np.ndarray, lo: float, hi: float) -> np.ndarray:
    """Green (``lo``) to yellow to red (``hi``) per value ``(N,)`` -> ``(N, 3)`` uint8; grey
    where NaN."""
    u = np.clip((np.asarray(x, dtype=np.float64) - lo) / (hi - lo), 0.0, 1.0)
    rgb = np.stack([255 * np.minimum(1, 2 * u), 200 * np.minimum(1, 2 - 2 * u),
                    np.full_like(u, 40)], -1)
    rgb = np.where(np.isfinite(u)[:, None], rgb, 150)
    return rgb.astype(np.uint8)


class MotionViewer:
    """A local viser server showing one or more :class:`MotionView` side by side.

    Args:
        views: The motions.
        host: Address to serve on (default ``127.0.0.1``: this machine only).
        port: Port (default 8080; viser takes the next free one if taken).
        spacing: Sideways shift between motions, metres (default from their widths).
        speed: Initial playback speed (1 = real time).
        environment: viser's image-based (HDRI) lighting and shadows; off by default: the
            skeleton reads as well without, and the first picture comes about 4 times sooner
            where the browser renders WebGL in software (measured in docs/viewer.md).
    """

    def __init__(self, views: Sequence[MotionView], host: str = "127.0.0.1", port: int = 8080,
                 spacing: float | None = None, speed: float = 1.0, environment: bool = False):
        try:
            import viser
        except ImportError:
            raise ImportError("the viewer needs viser: pip install 'kinepose_torch[viewer]'"
                              ) from None
        if not views:
            raise ValueError("views: give at least one motion")
        self.views = list(views)
        self.frames = max(v.num_frames for v in self.views)
        self.fps = self.views[0].fps
        if spacing is None:
            widths = [float(np.nanmax(np.ptp(v.positions[..., 1], axis=-1))) for v in self.views]
            spacing = max(1.0, 1.6 * max(widths))
        self.spacing = float(spacing)
        self._lock = threading.Lock()
        self._stop = threading.Event()
        self._selected: tuple[int, int] | None = None
        self.server = viser.ViserServer(host=host, port=port, label="kinepose", verbose=False)
        self.server.gui.configure_theme(show_share_button=False, control_width="medium")
        self.server.scene.set_up_direction("+z")
        if not environment:
            self.server.scene.configure_environment_map(hdri=None)
            self.server.scene.configure_default_lights(cast_shadow=False)
        self._build_scene()
        self._build_gui(speed)
        self.set_frame(0)
        self._player = threading.Thread(target=self._play_loop, daemon=True)
        self._player.start()

    # ------------------------------------------------------------------ set-up
    def offset(self, i: int) -> np.ndarray:
        """Where motion ``i`` is drawn relative to its data (metres)."""
        return np.array([0.0, self.spacing * i, 0.0])

    def _build_scene(self) -> None:
        scene = self.server.scene
        pos = np.concatenate([v.positions.reshape(-1, 3) + self.offset(i)
                              for i, v in enumerate(self.views)])
        pos = pos[np.isfinite(pos).all(-1)]
        lo, hi = pos.min(0), pos.max(0)
        centre = (lo + hi) / 2
        size = float(max(2.0, (hi - lo)[:2].max() + 1.0))
        scene.add_grid("/floor", width=size, height=size, plane="xy", position=(
            float(centre[0]), float(centre[1]), 0.0), cell_size=0.25, section_size=1.0)
        self.centre = centre
        height = float(max(hi[2] - lo[2], 1.0))
        self.camera_position = centre + np.array([1.3 * height + 0.35 * size, 0.0,
                                                  0.35 * height])
        self.camera_look_at = centre
        self.camera_fov = float(np.radians(50.0))
        cam = self.server.initial_camera
        cam.position = self.camera_position.astype(np.float64)
        cam.look_at = self.camera_look_at.astype(np.float64)
        cam.fov = self.camera_fov
        self._bones: list[Any] = []
        self._joints: list[list[Any]] = []
        self._kp: list[Any] = []
        self._kp_links: list[Any] = []
        for i, v in enumerate(self.views):
            sides = [body_side(n) for n in v.joint_names]
            links = [(p, j) for j, p in enumerate(v.parents) if p >= 0]
            colours = np.array([[SIDE_RGB[sides[j]]] * 2 for _, j in links], dtype=np.uint8)
            self._bones.append((links, scene.add_line_segments(
                f"/motion{i}/links", np.zeros((len(links), 2, 3)), colours, thickness=0.035)))
            joints = []
            for j, name in enumerate(v.joint_names):
                h = scene.add_icosphere(f"/motion{i}/joints/{name}", radius=0.03,
                                        color=JOINT_RGB, subdivisions=2)
                h.on_click(self._click_handler(i, j))
                joints.append(h)
            self._joints.append(joints)
            if v.keypoints is not None:
                self._kp.append(scene.add_point_cloud(
                    f"/motion{i}/keypoints", np.zeros((v.keypoints.shape[1], 3)),
                    KEYPOINT_RGB, point_size=0.035, point_shape="circle"))
                self._kp_links.append(scene.add_line_segments(
                    f"/motion{i}/keypoint_links", np.zeros((max(1, len(v.keypoint_links)), 2, 3)),
                    KEYPOINT_RGB, thickness=0.012))
            else:
                self._kp.append(None)
                self._kp_links.append(None)
            top = np.nanmax(v.positions[..., 2]) + 0.25
            root = np.nanmean(v.positions[:, 0], axis=0) + self.offset(i)
            scene.add_label(f"/motion{i}/name", v.name, position=(float(root[0]), float(root[1]),
                                                                   float(top)))

    def _build_gui(self, speed: float) -> None:
        gui = self.server.gui
        self.play_button = gui.add_button("play / pause")
        self.frame_slider = gui.add_slider("frame", min=0, max=max(1, self.frames - 1), step=1,
                                           initial_value=0)
        self.speed = gui.add_slider("speed", min=0.1, max=4.0, step=0.1, initial_value=speed)
        self.colour_by = gui.add_dropdown("joint colour", ERROR_COLOURS, initial_value="plain")
        self.show_keypoints = gui.add_checkbox("keypoints", initial_value=True)
        self.time_text = gui.add_markdown("")
        self.joint_info = gui.add_markdown("*click a joint to see its angles and ROM*")
        self.playing = False

        @self.play_button.on_click
        def _(_event: Any) -> None:
            self.playing = not self.playing

        @self.frame_slider.on_update
        def _(_event: Any) -> None:
            self._draw(int(self.frame_slider.value))

        @self.colour_by.on_update
        def _(_event: Any) -> None:
            self._draw(self.frame)

        @self.show_keypoints.on_update
        def _(_event: Any) -> None:
            for h in self._kp + self._kp_links:
                if h is not None:
                    h.visible = bool(self.show_keypoints.value)

    # ------------------------------------------------------------------ drawing
    @property
    def frame(self) -> int:
        """The frame shown."""
        return int(self.frame_slider.value)

    def set_frame(self, t: int) -> None:
        """Show frame ``t`` (moves the slider; clamped to the clip)."""
        t = int(min(max(t, 0), self.frames - 1))
        if int(self.frame_slider.value) != t:
            self.frame_slider.value = t  # type: ignore[misc]  # its on_update draws
        else:
            self._draw(t)

    def joint_colours(self, i: int, t: int) -> np.ndarray:
        """``(J, 3)`` uint8 joint colours of motion ``i`` at frame ``t``."""
        v = self.views[i]
        mode = self.colour_by.value
        if mode == "link error" and v.joint_error_deg is not None:
            err = v.link_error_deg
            hi = float(np.nanpercentile(err, 99)) if err is not None and np.isfinite(err).any() \
                else 20.0
            return error_rgb(v.joint_error_deg[t], 0.0, max(5.0, hi))
        if mode == "ROM use" and v.rom_use is not None:
            return error_rgb(v.rom_use[t], 0.5, 1.0)
        return np.tile(np.array(JOINT_RGB, dtype=np.uint8), (len(v.joint_names), 1))

    def _draw(self, t: int) -> None:
        with self._lock, self.server.atomic():
            for i, v in enumerate(self.views):
                f = min(t, v.num_frames - 1)
                p = v.positions[f] + self.offset(i)
                links, handle = self._bones[i]
                handle.points = np.stack([p[[a for a, _ in links]], p[[b for _, b in links]]], 1)
                colours = self.joint_colours(i, f)
                for j, h in enumerate(self._joints[i]):
                    h.position = p[j].astype(np.float64)
                    r, g, b = (int(c) for c in colours[j])
                    h.color = (r, g, b)
                if v.keypoints is not None and self._kp[i] is not None:
                    k = np.nan_to_num(v.keypoints[f] + self.offset(i), nan=-1e3)
                    self._kp[i].points = k
                    if v.keypoint_links:
                        self._kp_links[i].points = np.stack(
                            [k[[a for a, _ in v.keypoint_links]],
                             k[[b for _, b in v.keypoint_links]]], 1)
            self.time_text.content = f"frame **{t}** / {self.frames - 1}, t = {t / self.fps:.2f} s"
            if self._selected is not None:
                self.joint_info.content = self.joint_text(*self._selected, t)

    def joint_text(self, i: int, j: int, t: int) -> str:
        """Markdown: joint ``j`` of motion ``i`` at frame ``t`` (angles, ROM, use, error)."""
        v = self.views[i]
        f = min(t, v.num_frames - 1)
        lines = [f"**{v.joint_names[j]}** ({v.name}, frame {f})", ""]
        if v.joint_error_deg is not None and np.isfinite(v.joint_error_deg[f, j]):
            lines.append(f"- link error {v.joint_error_deg[f, j]:.1f} deg")
        if v.rom_use is not None and np.isfinite(v.rom_use[f, j]):
            lines.append(f"- ROM use {100 * v.rom_use[f, j]:.0f} %")
        if v.params_deg is not None and v.lower_deg is not None and v.upper_deg is not None:
            lines += ["", "| DOF | angle (deg) | ROM (deg) |", "|---|---:|---:|"]
            for k, owner in enumerate(v.param_joint):
                if owner != j:
                    continue
                lo, hi = v.lower_deg[k], v.upper_deg[k]
                rom = "free" if not np.isfinite(lo) else f"[{lo:.0f}, {hi:.0f}]"
                lines.append(f"| {v.param_names[k]} | {v.params_deg[f, k]:.1f} | {rom} |")
        return "\n".join(lines)

    def select_joint(self, i: int, joint: int | str) -> None:
        """Show joint ``joint`` (index or name) of motion ``i`` in the panel, as a click on it
        does; it follows the frame from then on."""
        j = self.views[i].joint_names.index(joint) if isinstance(joint, str) else int(joint)
        self._selected = (i, j)
        self.joint_info.content = self.joint_text(i, j, self.frame)

    def _click_handler(self, i: int, j: int):
        def handler(_event: Any) -> None:
            self.select_joint(i, j)
        return handler

    def _play_loop(self) -> None:
        last = time.monotonic()
        acc = 0.0
        while not self._stop.wait(1.0 / 60.0):
            now = time.monotonic()
            if self.playing:
                acc += (now - last) * self.fps * float(self.speed.value)
                step = int(acc)
                if step:
                    acc -= step
                    self.set_frame((self.frame + step) % self.frames)
            else:
                acc = 0.0
            last = now

    # ------------------------------------------------------------------ lifetime
    @property
    def url(self) -> str:
        """The page's address."""
        host = self.server.get_host()
        return f"http://{'127.0.0.1' if host in ('0.0.0.0', '') else host}:" \
               f"{self.server.get_port()}"

    def wait(self) -> None:
        """Serve until Ctrl-C (then stop)."""
        try:
            while not self._stop.wait(0.5):
                pass
        except KeyboardInterrupt:
            pass
        finally:
            self.close()

    def close(self) -> None:
        """Stop the player and the server."""
        self._stop.set()
        self.server.stop()


def view(result: Any, keypoints: Any = None, *, fps: float = 30.0,
         keypoint_names: list[str] | None = None, root_positions: Any = None,
         others: Sequence[MotionView] = (), block: bool = True, **server_kw: Any
         ) -> MotionViewer:
    """Show a fit in the browser: ``kp.view(result, keypoints)``.

    Args:
        result: A one-sequence :class:`~kinepose_torch.ik.result.FitResult` (or a
            :class:`MotionView`).
        keypoints: ``(T, K, 3)`` the keypoints it was fitted to (skeleton frame; default
            layout H36M-17).
        fps: Frame rate for playback.
        others: More motions to show beside it.
        block: Serve until Ctrl-C (else return the running viewer; ``.close()`` it).
        server_kw: ``host``, ``port``, ``spacing``, ``speed`` of :class:`MotionViewer`.
    Returns:
        The :class:`MotionViewer` (closed when ``block``).
    """
    first = result if isinstance(result, MotionView) else motion_view_from_result(
        result, keypoints, fps=fps, keypoint_names=keypoint_names,
        root_positions=root_positions)
    viewer = MotionViewer([first, *others], **server_kw)
    print(f"kinepose view: {viewer.url} (Ctrl-C to stop)" if block else
          f"kinepose view: {viewer.url}")
    if block:
        viewer.wait()
    return viewer
