"""A real headless browser for the tests: Debian's ``chromium`` driven over the DevTools
protocol (a websocket on 127.0.0.1), no driver binary needed.

:func:`find_chromium` gives the executable or ``None`` (tests then skip). :class:`Browser`
opens one page, navigates, evaluates JavaScript, sends real input events, records every
request the page makes and takes screenshots (decoded to ``(H, W, 3)`` uint8 arrays).
"""

from __future__ import annotations

import base64
import io
import itertools
import json
import os
import shutil
import subprocess
import tempfile
import time
import urllib.request
from pathlib import Path
from typing import Any

import numpy as np

CHROMIUM_NAMES = ("chromium", "chromium-browser", "google-chrome", "google-chrome-stable")


def find_chromium() -> str | None:
    """The headless browser: ``$KINEPOSE_CHROMIUM`` or the first of :data:`CHROMIUM_NAMES`
    on the PATH."""
    named = os.environ.get("KINEPOSE_CHROMIUM")
    if named:
        return named
    for n in CHROMIUM_NAMES:
        found = shutil.which(n)
        if found:
            return found
    return None


class Browser:
    """One headless chromium with one page (use as a context manager)."""

    def __init__(self, width: int = 1280, height: int = 900, offline: bool = False,
                 local_only: bool = False):
        """``offline``: the network is off (DevTools' offline emulation: only ``file://``
        and ``data:`` load); ``local_only``: no host name resolves, so only addresses given
        as 127.0.0.1 are reached (for a page served on this machine). Every request the page
        makes is recorded in :attr:`requests` either way."""
        from websockets.sync.client import connect

        exe = find_chromium()
        if exe is None:
            raise RuntimeError("no chromium")
        self._profile = tempfile.mkdtemp(prefix="kinepose-chromium-")
        args = [exe, "--headless=new", "--no-sandbox", "--use-angle=swiftshader",
                "--enable-unsafe-swiftshader", "--disable-gpu", "--disable-background-networking",
                "--disable-component-update", "--no-first-run", "--disable-extensions",
                "--disable-sync", "--mute-audio", f"--user-data-dir={self._profile}",
                f"--window-size={width},{height}", "--remote-debugging-port=0",
                "--remote-allow-origins=*", "about:blank"]
        if offline or local_only:  # no name resolves: only file:// and 127.0.0.1
            args.insert(1, "--host-resolver-rules=MAP * ~NOTFOUND, EXCLUDE 127.0.0.1")
        self._proc = subprocess.Popen(args, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
        port_file = Path(self._profile) / "DevToolsActivePort"
        deadline = time.monotonic() + 30
        while not (port_file.is_file() and port_file.read_text().strip()):
            if time.monotonic() > deadline or self._proc.poll() is not None:
                self.close()
                raise RuntimeError("chromium did not start")
            time.sleep(0.05)
        port = int(port_file.read_text().split()[0])
        with urllib.request.urlopen(f"http://127.0.0.1:{port}/json/list", timeout=10) as r:
            pages = [t for t in json.loads(r.read()) if t.get("type") == "page"]
        self._ws = connect(pages[0]["webSocketDebuggerUrl"], max_size=None, open_timeout=10)
        self._ids = itertools.count(1)
        self.requests: list[str] = []
        self.console_errors: list[str] = []
        self.send("Page.enable")
        self.send("Network.enable")
        self.send("Runtime.enable")
        if offline:
            self.send("Network.emulateNetworkConditions", offline=True, latency=0,
                      downloadThroughput=-1, uploadThroughput=-1)

    def _event(self, msg: dict[str, Any]) -> None:
        method = msg.get("method")
        if method == "Network.requestWillBeSent":
            self.requests.append(msg["params"]["request"]["url"])
        elif method == "Runtime.exceptionThrown":
            self.console_errors.append(json.dumps(msg["params"]["exceptionDetails"])[:500])

    def send(self, method: str, timeout: float = 60.0, **params: Any) -> dict[str, Any]:
        """One DevTools command; returns its result (events meanwhile are recorded)."""
        i = next(self._ids)
        self._ws.send(json.dumps({"id": i, "method": method, "params": params}))
        deadline = time.monotonic() + timeout
        while True:
            msg = json.loads(self._ws.recv(timeout=max(0.01, deadline - time.monotonic())))
            if msg.get("id") == i:
                if "error" in msg:
                    raise RuntimeError(f"{method}: {msg['error']}")
                return msg.get("result", {})
            self._event(msg)

    def goto(self, url: str) -> None:
        self.send("Page.navigate", url=url)

    def eval(self, expression: str) -> Any:
        """The value of a JavaScript expression (promises awaited)."""
        r = self.send("Runtime.evaluate", expression=expression, returnByValue=True,
                      awaitPromise=True)
        if "exceptionDetails" in r:
            raise RuntimeError(f"{expression}: {r['exceptionDetails']}")
        return r["result"].get("value")

    def wait_for(self, expression: str, timeout: float = 30.0) -> Any:
        """Poll a JavaScript expression until it is truthy; returns its value."""
        deadline = time.monotonic() + timeout
        while True:
            try:
                v = self.eval(expression)
            except RuntimeError:
                v = None
            if v:
                return v
            if time.monotonic() > deadline:
                raise TimeoutError(f"waited {timeout} s for {expression}")
            time.sleep(0.1)

    def key(self, key: str, code: str, keycode: int) -> None:
        """Press and release a key (a real input event to the focused element)."""
        for kind in ("keyDown", "keyUp"):
            self.send("Input.dispatchKeyEvent", type=kind, key=key, code=code,
                      windowsVirtualKeyCode=keycode, nativeVirtualKeyCode=keycode)

    def type_text(self, text: str) -> None:
        self.send("Input.insertText", text=text)

    def click(self, x: float, y: float) -> None:
        for kind in ("mousePressed", "mouseReleased"):
            self.send("Input.dispatchMouseEvent", type=kind, x=x, y=y, button="left",
                      clickCount=1)

    def screenshot(self, path: str | os.PathLike | None = None) -> np.ndarray:
        """The viewport as ``(H, W, 3)`` uint8 (and the PNG at ``path``)."""
        from PIL import Image

        png = base64.b64decode(self.send("Page.captureScreenshot", format="png")["data"])
        if path is not None:
            Path(path).write_bytes(png)
        return np.asarray(Image.open(io.BytesIO(png)).convert("RGB"))

    def close(self) -> None:
        ws = getattr(self, "_ws", None)
        if ws is not None:
            try:
                ws.close()
            except Exception:  # noqa: BLE001 - closing a dead socket
                pass
        if self._proc.poll() is None:
            self._proc.terminate()
            try:
                self._proc.wait(timeout=10)
            except subprocess.TimeoutExpired:
                self._proc.kill()
                self._proc.wait()
        shutil.rmtree(self._profile, ignore_errors=True)

    def __enter__(self) -> Browser:
        return self

    def __exit__(self, *exc: Any) -> None:
        self.close()


def colour_near(image: np.ndarray, xy: tuple[float, float], rgb: tuple[int, int, int],
                radius: int = 4, tol: int = 40) -> bool:
    """Whether any pixel within ``radius`` of ``xy`` (x right, y down) is within ``tol`` of
    ``rgb`` in every channel."""
    h, w = image.shape[:2]
    x, y = int(round(xy[0])), int(round(xy[1]))
    patch = image[max(0, y - radius):min(h, y + radius + 1),
                  max(0, x - radius):min(w, x + radius + 1)].astype(int)
    if not patch.size:
        return False
    return bool((np.abs(patch - np.array(rgb)).max(-1) <= tol).any())


def hex_rgb(colour: str) -> tuple[int, int, int]:
    c = colour.lstrip("#")
    return int(c[0:2], 16), int(c[2:4], 16), int(c[4:6], 16)
