"""The web viewer in a real browser: `crawler replay RUN --web` serves a replay, headless Chromium (Debian's, driven
by playwright) loads it, and the 3-D view shows the robot's torso.

Where Chromium is missing the test is skipped with the install command; `.ci/run` installs it and sets
CRAWLER_REQUIRE_ALL=1, under which a missing Chromium fails the test instead.
"""

from __future__ import annotations

import os
import queue
import signal
import socket
import subprocess
import sys
import threading
import time
from pathlib import Path

import numpy as np
import pytest
from polling import wait_for

from crawler.cli.viewer import free_port
from crawler.envs import EnvConfig
from crawler.runs import RunConfig, start_session

CHROMIUM = Path("/usr/bin/chromium")  # tests/conftest.py's needs("chromium") checks the same path
# Software WebGL (no GPU here) and no background connections: this machine's network is closed.
CHROMIUM_ARGS = [
    "--no-sandbox",
    "--use-angle=swiftshader",
    "--enable-unsafe-swiftshader",
    "--disable-background-networking",
    "--disable-component-update",
    "--no-first-run",
]
VIEWPORT = {"width": 1280, "height": 800}
# The replay blueprint puts the 3-D view in the left 3/5 of the page, under the viewer's top bar.
VIEW_REGION = (slice(40, 780), slice(0, 760))
TORSO_PIXELS = 400  # a torso seen from 0.8 m covers tens of thousands; the sky, floor and UI none
LOAD_SECONDS = 150  # software rendering of the viewer is slow: the robot showed after 10-15 s here (2026-12-16)


def torso_pixels(image: np.ndarray) -> int:
    """Pixels of the torso's blue (rgba 0.35 0.55 0.85; lit faces measured (84, 132, 204) and (59, 93, 143)) in an
    RGB image; the sky (170, 196, 228 in rerun, 189, 211, 240 in videos) and the
    grey floor are far less blue."""
    red, green, blue = (image[..., i].astype(np.int32) for i in range(3))
    return int(np.count_nonzero((blue > 120) & (blue - red > 75) & (green > red)))


def _browser():  # type: ignore[no-untyped-def]
    try:
        from playwright.sync_api import sync_playwright
    except ImportError:
        pytest.fail("playwright is not installed: pip install -e '.[dev]'")
    return sync_playwright()


def _read_url(process: subprocess.Popen, timeout: float) -> str:
    """The web viewer's address from the replay's output (the line it prints before serving); a thread reads
    the lines, since a text pipe's buffer hides them from select()."""
    lines: queue.Queue[str] = queue.Queue()
    threading.Thread(target=lambda: [lines.put(line) for line in process.stdout], daemon=True).start()  # type: ignore[union-attr]
    seen = []
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        try:
            line = lines.get(timeout=1)
        except queue.Empty:
            if process.poll() is not None:
                break
            continue
        seen.append(line)
        if "web viewer:" in line:
            return line.split("web viewer:")[1].split()[0]
    process.kill()
    pytest.fail(f"no web viewer address printed; output: {''.join(seen)!r}; errors: {process.stderr.read()!r}")  # type: ignore[union-attr]


def test_the_torso_test_sees_no_torso_in_the_sky_or_the_floor() -> None:
    sky, floor = np.full((10, 10, 3), (170, 196, 228), np.uint8), np.full((10, 10, 3), (150, 150, 145), np.uint8)
    torso = np.full((10, 10, 3), (89, 140, 217), np.uint8)
    assert torso_pixels(sky) == torso_pixels(floor) == 0 and torso_pixels(torso) == 100


@pytest.mark.slow  # 21 s of software rendering in a fresh clone (2026-12-18)
@pytest.mark.needs("chromium")
def test_the_web_viewer_shows_the_replayed_robot(tmp_path: Path) -> None:
    env = EnvConfig(arm_buckets=5, hand_buckets=7)
    start_session(
        RunConfig(agent="rmax", decisions=200, eval_interval=100, env_config=env), tmp_path / "run", record=False
    )
    port = free_port()
    command = [sys.executable, "-m", "crawler.cli", "replay", str(tmp_path / "run"), "--decisions", "6"]
    process = subprocess.Popen(
        [*command, "--web", "--port", str(port)],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
        env={**os.environ, "MUJOCO_GL": "egl"},
    )
    try:
        url = _read_url(process, timeout=120)
        assert url.startswith(f"http://127.0.0.1:{port}/")
        with _browser() as playwright:
            browser = playwright.chromium.launch(executable_path=str(CHROMIUM), args=CHROMIUM_ARGS)
            page = browser.new_page(viewport=VIEWPORT)
            page.goto(url)
            shot = tmp_path / "viewer.png"

            def torso_shown() -> bool:
                page.screenshot(path=str(shot))
                return torso_pixels(_png(shot)[VIEW_REGION]) >= TORSO_PIXELS

            # A screenshot costs the software renderer a frame: look once a second, not as fast as we can.
            seen = f"{TORSO_PIXELS} torso pixels in the 3-D view (see {shot})"
            wait_for(torso_shown, LOAD_SECONDS, seen, process, every=1.0)
            browser.close()
        # The same port again: one line and exit 2, before any simulating.
        taken = subprocess.run([*command, "--web", "--port", str(port)], capture_output=True, text=True, timeout=120)
        assert taken.returncode == 2
        assert taken.stderr.strip().count("\n") == 0 and f"port {port}" in taken.stderr, taken.stderr
    finally:
        process.send_signal(signal.SIGINT)
        try:
            code = process.wait(timeout=30)
        except subprocess.TimeoutExpired:
            process.kill()
            raise
    assert code == 0
    # The viewer went with it: nothing serves the port any more (rerun's entry point runs a child binary).
    wait_for(lambda: not _serves(port), 10, f"the web viewer leaving port {port} after the replay stopped")


def _serves(port: int) -> bool:
    with socket.socket() as probe:
        return probe.connect_ex(("127.0.0.1", port)) == 0


def _png(path: Path) -> np.ndarray:
    import matplotlib.image

    image = matplotlib.image.imread(str(path))
    return (image[..., :3] * 255).astype(np.uint8) if image.dtype != np.uint8 else image[..., :3]
