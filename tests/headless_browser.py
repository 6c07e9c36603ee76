"""A headless Chromium driven over the DevTools protocol (websocket-client, no Node): open a page, list its images,
catch its console errors, screenshot a region. For the browser test of the built book (``make browser-test``)."""

from __future__ import annotations

import base64
import io
import itertools
import json
import shutil
import subprocess
import tempfile
import time
import urllib.request
from pathlib import Path

import numpy as np

START_S = 30.0
"""How long Chromium may take to open its DevTools port."""
LOAD_S = 30.0
"""How long a page may take to load."""
IMAGES = """Array.from(document.images).map(i => {
  const r = i.getBoundingClientRect();
  return {src: i.currentSrc || i.src, complete: i.complete, width: i.naturalWidth,
          x: r.left + window.scrollX, y: r.top + window.scrollY, w: r.width, h: r.height};
})"""


def chromium() -> str | None:
    return shutil.which("chromium") or shutil.which("chromium-browser")


class Browser:
    """One headless Chromium (its own profile folder), one page; stopped by its process id on close."""

    def __init__(self, executable: str) -> None:
        import websocket

        self.profile = Path(tempfile.mkdtemp(prefix="carl-chromium-"))
        self.process = subprocess.Popen(
            [
                executable,
                "--headless",
                "--no-sandbox",
                "--disable-gpu",
                "--no-first-run",
                "--allow-file-access-from-files",
                "--window-size=1280,900",
                "--remote-debugging-port=0",
                f"--user-data-dir={self.profile}",
                "about:blank",
            ],
            stdout=subprocess.DEVNULL,
            stderr=subprocess.DEVNULL,
        )
        self.socket = None
        try:
            port = self._port()
            with urllib.request.urlopen(f"http://127.0.0.1:{port}/json/list", timeout=10) as answer:
                page = next(t for t in json.load(answer) if t["type"] == "page")
            # no Origin header: Chromium refuses a DevTools connection from an origin it was not told to allow
            url = page["webSocketDebuggerUrl"]
            self.socket = websocket.create_connection(url, timeout=LOAD_S, suppress_origin=True)
            self.ids = itertools.count(1)
            self.events: list[dict] = []
            for domain in ("Page", "Runtime", "Log"):
                self.call(f"{domain}.enable")
        except BaseException:
            self.close()  # no browser or profile folder left behind
            raise

    def _port(self) -> int:
        active = self.profile / "DevToolsActivePort"
        deadline = time.monotonic() + START_S
        while time.monotonic() < deadline:
            if active.is_file() and active.read_text().strip():
                return int(active.read_text().split()[0])
            if self.process.poll() is not None:
                raise RuntimeError(f"chromium exited with {self.process.returncode} before it opened its port")
            time.sleep(0.1)
        raise RuntimeError(f"chromium opened no DevTools port in {START_S:g} s")

    def call(self, method: str, **params) -> dict:
        """Send one command and wait for its answer; the events that arrive meanwhile are kept."""
        ident = next(self.ids)
        self.socket.send(json.dumps({"id": ident, "method": method, "params": params}))
        while True:
            message = json.loads(self.socket.recv())
            if message.get("id") == ident:
                if "error" in message:
                    raise RuntimeError(f"{method}: {message['error']}")
                return message.get("result", {})
            self.events.append(message)

    def open(self, url: str) -> None:
        """Load ``url`` and wait for its load event; the events of the page before are dropped."""
        self.events = []
        self.call("Page.navigate", url=url)
        deadline = time.monotonic() + LOAD_S
        while not any(e.get("method") == "Page.loadEventFired" for e in self.events):
            if time.monotonic() > deadline:
                raise RuntimeError(f"{url} did not load in {LOAD_S:g} s")
            self.events.append(json.loads(self.socket.recv()))

    def console_errors(self) -> list[str]:
        """The page's uncaught exceptions, console.error calls and error log entries (a missing file among them)."""
        found = []
        for event in self.events:
            method, params = event.get("method"), event.get("params", {})
            if method == "Runtime.exceptionThrown":
                found.append(params["exceptionDetails"].get("text", "exception"))
            elif method == "Runtime.consoleAPICalled" and params.get("type") == "error":
                found.append(" ".join(str(a.get("value", a.get("description", ""))) for a in params.get("args", [])))
            elif method == "Log.entryAdded" and params["entry"].get("level") == "error":
                found.append(f"{params['entry'].get('text')} ({params['entry'].get('url', '')})")
        return found

    def images(self) -> list[dict]:
        answer = self.call("Runtime.evaluate", expression=IMAGES, returnByValue=True)
        return answer["result"]["value"]

    def region(self, x: float, y: float, w: float, h: float) -> np.ndarray:
        """The page's pixels in that rectangle (page coordinates), grey levels."""
        from PIL import Image

        clip = {"x": x, "y": y, "width": max(w, 1), "height": max(h, 1), "scale": 1}
        shot = self.call("Page.captureScreenshot", format="png", clip=clip, captureBeyondViewport=True)
        with Image.open(io.BytesIO(base64.b64decode(shot["data"]))) as image:
            return np.asarray(image.convert("L"), dtype=float)

    def close(self) -> None:
        try:
            if self.socket is not None:
                self.socket.close()
        finally:
            self.process.terminate()  # by its own process id: no other chromium is touched
            try:
                self.process.wait(timeout=10)
            except subprocess.TimeoutExpired:
                self.process.kill()
            shutil.rmtree(self.profile, ignore_errors=True)


def figure_problems(browser: Browser, url: str, min_std: float = 5.0) -> list[str]:
    """What is wrong with the figures of the page at ``url``: an image that did not load (or has no pixels), one
    whose drawn region is blank, a console error."""
    browser.open(url)
    problems = [f"console: {e}" for e in browser.console_errors()]
    images = browser.images()
    for image in images:
        name = image["src"].rsplit("/", 1)[-1]
        if not image["complete"] or image["width"] == 0:
            problems.append(f"broken image {name}")
        elif image["w"] < 2 or image["h"] < 2:
            problems.append(f"image {name} drawn {image['w']:.0f} x {image['h']:.0f} px")
        elif browser.region(image["x"], image["y"], image["w"], image["h"]).std() < min_std:
            problems.append(f"image {name} is blank where it is drawn")
    return problems
