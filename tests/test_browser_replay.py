"""A recorded replay opens in headless Chromium and its WebGL canvas shows the robots.

Drives headless Chromium over the Chrome DevTools protocol (``--remote-debugging-pipe``: JSON
messages on file descriptors 3 and 4, no port, no websocket library), with software WebGL
(SwiftShader). It screenshots a blank page (the reference) and the demo's exported HTML
replay once the replay's scene is loaded, and checks that the replay's pixel variance is far
above the blank page's and that the orange iiwa links are in the picture. Skips when no
Chromium/Chrome binary is installed.

Why not ``chromium --headless --screenshot --virtual-time-budget=...``: with the replay
(whose scene arrives through ~250 ``fetch("data:...")`` calls) it hung about every other
run here (Chromium 156), and without a budget the screenshot races the scene loading.
"""

from __future__ import annotations

import base64
import fcntl
import io
import json
import os
import select
import shutil
import signal
import subprocess
import time
from pathlib import Path

import numpy as np
import pytest
from matplotlib.image import imread

from bimanual.course import demo
from bimanual.evaluation.runner import run_trial

CHROMIUM = shutil.which("chromium") or shutil.which("chromium-browser") or shutil.which("google-chrome")
BASH = shutil.which("bash") or "/bin/bash"
WIDTH, HEIGHT = 800, 600
# Headless and offline; software WebGL through ANGLE on SwiftShader (Chromium no longer falls
# back to SwiftShader silently, hence --enable-unsafe-swiftshader; fine for a local file).
CHROMIUM_FLAGS = [
    "--headless",
    "--no-sandbox",  # needed as root (containers, CI)
    "--disable-gpu",
    "--use-gl=angle",
    "--use-angle=swiftshader",
    "--enable-unsafe-swiftshader",
    "--disable-dev-shm-usage",
    "--disable-quic",
    "--no-first-run",
    "--disable-background-networking",
    "--disable-component-update",
    "--disable-sync",
    "--disable-extensions",
    "--hide-scrollbars",
    "--mute-audio",
    f"--window-size={WIDTH},{HEIGHT}",
]
TIMEOUT_S = 25  # per step (start, load, scene), generous for a loaded 2-core machine
# The demo's replay (framed by bimanual.station.visualization.frame_work) measures variance ~0.02
# and ~2 % orange pixels; a blank page 0, and a page whose WebGL fails draws no orange at all.
MIN_VARIANCE = 0.005
MIN_ORANGE = 0.002
# A trial's replay framed on the work: the two iiwas' orange links cover ~3-6 % of the view (the
# grey base and wrist, the black gripper and the bins around them cover more); Meshcat's default
# view, from far off with the camera boxes in it, shows them at under 1 %.
MIN_ORANGE_FRAMED = 0.02

pytestmark = [
    pytest.mark.slow,
    pytest.mark.skipif(CHROMIUM is None, reason="no chromium, chromium-browser or google-chrome binary on PATH"),
]

# True once the page's meshcat viewer holds meshes and the count has settled (scene loaded).
MESH_COUNT_JS = (
    "(() => { if (typeof viewer === 'undefined') return -1;"
    " let n = 0; viewer.scene.traverse(o => { if (o.isMesh) n++; }); return n; })()"
)


def _move_fd_above_9(fd: int) -> int:
    """Returns a duplicate of ``fd`` numbered 10 or more and closes ``fd``."""
    moved = fcntl.fcntl(fd, fcntl.F_DUPFD, 10)
    os.close(fd)
    return moved


class Chromium:
    """Headless Chromium driven over the DevTools protocol on a pipe (fds 3 and 4)."""

    def __init__(self, profile: Path):
        to_chrome_r, self._to_chrome = os.pipe()
        self._from_chrome, from_chrome_w = os.pipe()
        # The child's ends move to fds >= 10, so that they cannot be 3 or 4 themselves.
        to_chrome_r, from_chrome_w = (_move_fd_above_9(fd) for fd in (to_chrome_r, from_chrome_w))
        # bash maps our pipe ends to the fds 3 (commands in) and 4 (replies out) that
        # --remote-debugging-pipe uses (dash cannot redirect fds > 9); no preexec_fn, which
        # is unsafe with Meshcat's server threads running.
        script = f'exec "$0" "$@" 3<&{to_chrome_r} 4>&{from_chrome_w} {to_chrome_r}<&- {from_chrome_w}>&-'
        command = [BASH, "-c", script, CHROMIUM, *CHROMIUM_FLAGS, f"--user-data-dir={profile}",
                   "--remote-debugging-pipe", "about:blank"]
        self.process = subprocess.Popen(
            command, pass_fds=(to_chrome_r, from_chrome_w), stdin=subprocess.DEVNULL,
            stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, start_new_session=True,
        )
        os.close(to_chrome_r)
        os.close(from_chrome_w)
        self._buffer = b""
        self._next_id = 0
        self.events: list[dict] = []
        target = self.call("Target.createTarget", {"url": "about:blank"})["targetId"]
        self.session = self.call("Target.attachToTarget", {"targetId": target, "flatten": True})["sessionId"]
        self.call("Page.enable", session=True)
        self.call("Emulation.setDeviceMetricsOverride",
                  {"width": WIDTH, "height": HEIGHT, "deviceScaleFactor": 1, "mobile": False}, session=True)

    def _read_message(self, deadline: float) -> dict:
        while b"\0" not in self._buffer:
            remaining = deadline - time.monotonic()
            if remaining <= 0 or not select.select([self._from_chrome], [], [], remaining)[0]:
                raise TimeoutError("no reply from chromium")
            chunk = os.read(self._from_chrome, 1 << 20)
            if not chunk:
                raise RuntimeError(f"chromium closed the pipe (exit {self.process.poll()})")
            self._buffer += chunk
        message, self._buffer = self._buffer.split(b"\0", 1)
        return json.loads(message)

    def call(self, method: str, params: dict | None = None, session: bool = False, timeout: float = TIMEOUT_S) -> dict:
        """Sends one command and returns its result (events that arrive meanwhile are kept)."""
        self._next_id += 1
        message = {"id": self._next_id, "method": method, "params": params or {}}
        if session:
            message["sessionId"] = self.session
        os.write(self._to_chrome, json.dumps(message).encode() + b"\0")
        deadline = time.monotonic() + timeout
        while True:
            reply = self._read_message(deadline)
            if reply.get("id") == self._next_id:
                if "error" in reply:
                    raise RuntimeError(f"{method}: {reply['error']}")
                return reply["result"]
            self.events.append(reply)

    def wait_event(self, method: str, timeout: float = TIMEOUT_S) -> dict:
        """Returns the first (kept or new) event named ``method``."""
        deadline = time.monotonic() + timeout
        while True:
            for i, event in enumerate(self.events):
                if event.get("method") == method:
                    return self.events.pop(i)
            self.events.append(self._read_message(deadline))

    def open(self, path: Path) -> None:
        """Navigates to a local file and waits for its load event."""
        self.events.clear()
        self.call("Page.navigate", {"url": path.resolve().as_uri()}, session=True)
        self.wait_event("Page.loadEventFired")

    def evaluate(self, expression: str):
        """Returns the value of a JavaScript expression in the page."""
        result = self.call("Runtime.evaluate", {"expression": expression, "returnByValue": True}, session=True)
        return result["result"].get("value")

    def screenshot(self, png: Path) -> np.ndarray:
        """Saves a PNG of the viewport and returns its pixels, float RGB in [0, 1]."""
        data = base64.b64decode(self.call("Page.captureScreenshot", {"format": "png"}, session=True)["data"])
        png.write_bytes(data)
        return imread(io.BytesIO(data), format="png")[..., :3]

    def close(self) -> None:
        try:
            self.call("Browser.close", timeout=5)
        except Exception:
            pass
        try:
            self.process.wait(timeout=10)
        except subprocess.TimeoutExpired:
            os.killpg(self.process.pid, signal.SIGKILL)
            self.process.wait()
        os.close(self._to_chrome)
        os.close(self._from_chrome)


def wait_for_scene(browser: Chromium, timeout: float = TIMEOUT_S) -> int:
    """Waits until the viewer holds meshes and their count is unchanged for 1 s; returns it."""
    deadline = time.monotonic() + timeout
    last, stable_since = None, time.monotonic()
    while time.monotonic() < deadline:
        count = browser.evaluate(MESH_COUNT_JS)
        if count != last:
            last, stable_since = count, time.monotonic()
        elif count and count > 0 and time.monotonic() - stable_since >= 1.0:
            return count
        time.sleep(0.2)
    raise AssertionError(f"the replay's scene did not load within {timeout} s (meshes: {last})")


def orange_fraction(rgb: np.ndarray) -> float:
    """Returns the fraction of pixels in the iiwa's orange (r high, g medium, b low)."""
    r, g, b = rgb[..., 0], rgb[..., 1], rgb[..., 2]
    return float(np.mean((r > 0.6) & (g > 0.2) & (g < 0.65) & (b < 0.3) & (r - g > 0.25)))


def capture(blank: Path, replay: Path, tmp_path: Path, attempt: int) -> tuple[np.ndarray, np.ndarray, int]:
    """Screenshots the blank page and, once its scene has loaded, the replay.

    Returns:
        (blank RGB, replay RGB, number of meshes in the replay's scene).
    """
    browser = Chromium(tmp_path / f"profile_{attempt}")
    try:
        browser.open(blank)
        blank_rgb = browser.screenshot(tmp_path / "blank.png")
        browser.open(replay)
        meshes = wait_for_scene(browser)
        time.sleep(1.5)  # the 1 s animation has played out; frames drawn
        rgb = browser.screenshot(tmp_path / "replay.png")
    finally:
        browser.close()
    return blank_rgb, rgb, meshes


def test_replay_renders_in_headless_chromium(meshcat, tmp_path):
    blank = tmp_path / "blank.html"
    blank.write_text("<!doctype html><html><head><title>blank</title></head><body></body></html>\n")
    replay = demo.run_demo(duration_s=1.0, out=tmp_path / "replay.html", meshcat=meshcat).path

    for attempt in range(2):  # one retry: a starved machine may start or draw late
        try:
            blank_rgb, rgb, meshes = capture(blank, replay, tmp_path, attempt)
        except (TimeoutError, RuntimeError, AssertionError):
            if attempt:
                raise
            continue
        variance, orange = float(rgb.var()), orange_fraction(rgb)
        if variance > MIN_VARIANCE and orange > MIN_ORANGE:
            break

    blank_variance = float(blank_rgb.var())
    print(f"\nmeshes {meshes}; pixel variance: blank {blank_variance:.2e}, replay {variance:.2e}; "
          f"orange {orange:.2%}; {tmp_path / 'replay.png'}")
    assert blank_rgb.shape[:2] == rgb.shape[:2] == (HEIGHT, WIDTH)
    assert variance > MIN_VARIANCE and variance > 100 * blank_variance, (
        f"replay looks blank: variance {variance:.2e} vs blank page {blank_variance:.2e}"
    )
    assert orange > MIN_ORANGE, f"no iiwa (orange) pixels in the replay: {orange:.2%}"


def screenshot_replay(replay: Path, tmp_path: Path) -> np.ndarray:
    """Returns the screenshot of a replay once its scene has loaded (one retry on a starved machine)."""
    blank = tmp_path / "blank.html"
    blank.write_text("<!doctype html><html><head><title>blank</title></head><body></body></html>\n")
    for attempt in range(2):
        try:
            return capture(blank, replay, tmp_path, attempt)[1]
        except (TimeoutError, RuntimeError, AssertionError):
            if attempt:
                raise
    raise AssertionError("unreachable")


def test_trial_replay_is_framed_on_the_arms(meshcat, tmp_path):
    """``run --record``'s replay opens on the arms and bins: the arms fill a good part of the view."""
    meshcat.Delete()
    replay = tmp_path / "trial.html"
    run_trial("geofenced", "shared_bin", seed=0, meshcat=meshcat, record=replay, time_limit_s=0.3)
    rgb = screenshot_replay(replay, tmp_path)
    orange = orange_fraction(rgb)
    print(f"\norange {orange:.2%}; {tmp_path / 'replay.png'}")
    assert orange > MIN_ORANGE_FRAMED, f"the arms fill only {orange:.2%} of the replay's first view"
