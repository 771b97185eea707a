"""Meshcat in a real browser: headless Chromium screenshots of the served page and the
static HTML must show the scene (not a blank or grey page)."""

from __future__ import annotations

import os
import shutil
import socket
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np
import pytest

pytestmark = pytest.mark.browser

CHROMIUM = shutil.which("chromium") or ("/usr/bin/chromium"
                                        if os.path.exists("/usr/bin/chromium") else None)

needs_chromium = pytest.mark.usefixtures("chromium")


@pytest.fixture
def chromium() -> str:
    """The headless browser (Debian's chromium, which ``make test`` installs)."""
    assert CHROMIUM is not None, "chromium is not installed: run `make debs` (make test does)"
    return CHROMIUM
STARTUP_TIMEOUT_S = 150


def free_port() -> int:
    with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def screenshot(url: str, out: Path, budget_ms: int = 15000, attempts: int = 2) -> np.ndarray:
    """Load ``url`` in headless Chromium and return the screenshot as (h, w, 3) uint8.

    A headless Chromium that hangs (seen once in many runs on a loaded machine, on the
    served page) is killed after 90 s and started again with a fresh profile, once.
    """
    from PIL import Image

    for attempt in range(attempts):
        with tempfile.TemporaryDirectory(prefix="chromium-profile-") as profile:
            try:
                proc = subprocess.run(
                    [CHROMIUM, "--headless", "--no-sandbox", "--disable-gpu",
                     "--disable-background-networking", "--disable-component-update",
                     "--disable-sync", "--no-first-run", f"--user-data-dir={profile}",
                     f"--screenshot={out}", "--window-size=800,600",
                     f"--virtual-time-budget={budget_ms}", url],
                    capture_output=True, text=True, timeout=90)
            except subprocess.TimeoutExpired:
                if attempt + 1 == attempts:
                    raise
                continue
        break
    assert out.exists(), f"no screenshot of {url}: {proc.stderr[-2000:]}"
    return np.asarray(Image.open(out).convert("RGB"))


def assert_shows_a_scene(image: np.ndarray) -> None:
    """Not blank: varied pixels, many colours, and saturated (non-grey) scene colours
    (the tree, the human, the palm targets): the background and grid alone are grey."""
    assert image.shape == (600, 800, 3)
    pixels = image.reshape(-1, 3).astype(int)
    assert pixels.std() > 10.0
    assert len(np.unique(pixels, axis=0)) > 200
    saturation = pixels.max(axis=1) - pixels.min(axis=1)
    assert np.count_nonzero(saturation > 60) > 300, "only grey pixels: no scene content"


@pytest.fixture(scope="module")
def served(tmp_path_factory):
    """``python -m highfive.visualize`` serving meshcat, after it wrote its static HTML."""
    out = tmp_path_factory.mktemp("visualize")
    html = out / "arch.html"
    port = free_port()
    proc = subprocess.Popen(
        [sys.executable, "-m", "highfive.visualize", "--scenario", "arch", "--seed", "0",
         "--port", str(port), "--html", str(html), "--time-limit", "10", "--improve", "0.3"],
        stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    url = None
    deadline = time.monotonic() + STARTUP_TIMEOUT_S
    try:
        while time.monotonic() < deadline:
            line = proc.stdout.readline()
            if not line:
                break
            if line.startswith("serving: "):
                url = line.split()[1]
                break
        assert url is not None, f"visualize did not start serving: {proc.stderr.read()}"
        yield url, html, out
    finally:
        proc.terminate()
        try:
            proc.wait(timeout=10)
        except subprocess.TimeoutExpired:
            proc.kill()
            proc.wait()


@needs_chromium
def test_served_page_renders_the_scene(served):
    url, _, out = served
    assert url.startswith("http://localhost:")
    assert_shows_a_scene(screenshot(url, out / "served.png"))


@needs_chromium
def test_static_html_renders_the_recording(served):
    _, html, out = served
    text = html.read_text()
    assert "<html" in text.lower() and len(text) > 100_000  # meshcat bundled, self-contained
    assert "animation" in text.lower()  # the recorded missions
    assert_shows_a_scene(screenshot(html.resolve().as_uri(), out / "static.png"))


def test_no_serve_needs_html_and_bad_scenario_exits_2(tmp_path):
    proc = subprocess.run([sys.executable, "-m", "highfive.visualize", "--scenario", "arch",
                           "--no-serve"], capture_output=True, text=True, timeout=60)
    assert proc.returncode == 2 and "Traceback" not in proc.stderr
    proc = subprocess.run([sys.executable, "-m", "highfive.visualize", "--scenario",
                           str(tmp_path / "missing.yaml"), "--html", str(tmp_path / "x.html"),
                           "--no-serve"], capture_output=True, text=True, timeout=60)
    assert proc.returncode == 2 and len(proc.stderr.strip().splitlines()) == 1
    assert not (tmp_path / "x.html").exists()
