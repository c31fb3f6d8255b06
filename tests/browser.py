"""Headless Chromium driven over the DevTools protocol (loopback): load, evaluate, screenshot.

Debian's ``chromium`` renders WebGL in software (SwiftShader). The browser listens for
DevTools on a free port of 127.0.0.1; one page stays open, so a test can take screenshots
before and after something happens, run JavaScript in the page (click a button), and poll
the rendered pixels instead of guessing how long the page takes.
"""

from __future__ import annotations

import base64
import io
import json
import shutil
import subprocess
import time
import urllib.request
from pathlib import Path

import numpy as np
from matplotlib import image
from websockets.sync.client import connect

CHROMIUM = shutil.which("chromium") or shutil.which("chromium-browser")


class Browser:
    """One headless Chromium page at ``url``, ``width`` × ``height`` pixels."""

    def __init__(self, url: str, profile: Path, width: int, height: int, port: int) -> None:
        if CHROMIUM is None:
            raise RuntimeError("chromium is not installed")
        self.width, self.height = width, height
        self._proc = subprocess.Popen(
            [
                CHROMIUM,
                "--headless",
                "--no-sandbox",  # root in CI
                "--use-angle=swiftshader",
                "--enable-unsafe-swiftshader",  # software WebGL: there is no GPU
                "--hide-scrollbars",
                "--remote-debugging-address=127.0.0.1",
                f"--remote-debugging-port={port}",
                f"--user-data-dir={profile}",
                f"--window-size={width},{height}",
                url,
            ],
            stdout=subprocess.DEVNULL,
            stderr=subprocess.DEVNULL,
        )
        self._next_id = 0
        try:
            self._ws = connect(self._page_socket(port), max_size=None, open_timeout=10.0)
            self.call(  # the window's size includes a window frame; the viewport is exact
                "Emulation.setDeviceMetricsOverride",
                width=width,
                height=height,
                deviceScaleFactor=1,
                mobile=False,
            )
        except BaseException:
            self.close()
            raise

    def _page_socket(self, port: int, timeout_s: float = 20.0) -> str:
        deadline = time.monotonic() + timeout_s
        while True:
            try:
                with urllib.request.urlopen(f"http://127.0.0.1:{port}/json/list", timeout=1) as r:
                    pages = [t for t in json.load(r) if t.get("type") == "page"]
                if pages:
                    return str(pages[0]["webSocketDebuggerUrl"])
            except OSError:
                pass
            if time.monotonic() > deadline or self._proc.poll() is not None:
                raise RuntimeError(f"chromium DevTools not up on 127.0.0.1:{port}")
            time.sleep(0.2)

    def call(self, method: str, **params: object) -> dict:
        """One DevTools command; returns its result (events in between are skipped)."""
        self._next_id += 1
        self._ws.send(json.dumps({"id": self._next_id, "method": method, "params": params}))
        while True:
            reply = json.loads(self._ws.recv(timeout=30.0))
            if reply.get("id") == self._next_id:
                if "error" in reply:
                    raise RuntimeError(f"{method}: {reply['error']}")
                return reply.get("result", {})

    def evaluate(self, expression: str) -> object:
        """Value of a JavaScript expression in the page."""
        result = self.call("Runtime.evaluate", expression=expression, returnByValue=True)
        return result.get("result", {}).get("value")

    def screenshot(self, path: Path | None = None) -> np.ndarray:
        """The page as RGB [0, 255] (height × width × 3); also saved as PNG at ``path``."""
        data = base64.b64decode(self.call("Page.captureScreenshot", format="png")["data"])
        if path is not None:
            path.write_bytes(data)
        return np.asarray(image.imread(io.BytesIO(data), format="png"))[:, :, :3] * 255.0

    def close(self) -> None:
        """Close the connection and stop the browser."""
        ws = getattr(self, "_ws", None)
        if ws is not None:
            ws.close()
        self._proc.terminate()
        try:
            self._proc.wait(timeout=5.0)
        except subprocess.TimeoutExpired:
            self._proc.kill()
            self._proc.wait()
