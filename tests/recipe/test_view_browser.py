"""The view page in a real browser: Debian's Chromium, headless.

The page writes its state into the DOM (``data-player`` on the body, the
current frame, the number of frames drawn, uncaught errors into
``#errors``); Chromium's ``--dump-dom`` after a virtual-time budget reads
it back, and ``--enable-logging=stderr`` shows any console message.  The
machine's network is closed, so every network-using feature of Chromium
is turned off and each run gets a new empty profile.

Skipped when /usr/bin/chromium is absent (``apt-get install chromium``).
"""
from __future__ import annotations

import os
import re
import subprocess

import numpy as np
import pytest

from gaitkit.mocap.bvh import write_bvh
from gaitkit.mocap.synthetic import walk
from gaitkit.recipe import view as V

CHROMIUM = "/usr/bin/chromium"
FLAGS = ["--headless", "--no-sandbox", "--disable-gpu", "--disable-quic", "--no-first-run",
         "--disable-background-networking", "--disable-component-update", "--disable-sync",
         "--disable-extensions", "--mute-audio"]


@pytest.fixture(scope="module")
def chromium():
    if not os.access(CHROMIUM, os.X_OK):
        pytest.skip(f"{CHROMIUM} is not installed (Debian: apt-get install chromium); "
                    f"the view page is not opened in a browser")
    return CHROMIUM


def _browse(chromium, page, profile, *extra, budget_ms=2000):
    """Run headless Chromium on `page`; returns (stdout, stderr)."""
    profile.mkdir()
    proc = subprocess.run([chromium, *FLAGS, f"--user-data-dir={profile}",
                           f"--virtual-time-budget={budget_ms}", *extra, page.as_uri()],
                          capture_output=True, text=True, timeout=180)
    assert proc.returncode == 0, proc.stderr[-2000:]
    return proc.stdout, proc.stderr


def _dom_state(dom):
    def one(pattern):
        m = re.search(pattern, dom, re.S)
        assert m is not None, (pattern, dom[:2000])
        return m.group(1)
    return {"player": one(r'<body[^>]*data-player="([a-z]+)"'),
            "frame": one(r'<span id="frame">([^<]*)</span>'),
            "drawn": int(one(r'<span id="drawn">(\d+)</span>')),
            "errors": one(r'<pre id="errors">(.*?)</pre>')}


@pytest.fixture(scope="module")
def page(tmp_path_factory):
    """A 4 s view of two walker takes (120 frames at 30 fps)."""
    folder = tmp_path_factory.mktemp("page")
    paths = []
    for style, seed in (("normal", 3), ("sad", 4)):
        p = folder / f"{style}.bvh"
        write_bvh(p, walk(style, seconds=4.0, fps=30.0, seed=seed))
        paths.append(p)
    out = folder / "view.html"
    V.view_files(paths, out)
    return out


def test_the_player_starts_advances_and_reports_no_error(chromium, page, tmp_path):
    dom, log = _browse(chromium, page, tmp_path / "profile", "--enable-logging=stderr",
                       "--v=0", "--dump-dom", budget_ms=2000)
    state = _dom_state(dom)
    assert state["player"] == "started"
    assert state["errors"] == ""
    # 2 s of (virtual) time at 30 fps: well past the first frame, not yet round
    frame = int(state["frame"])
    assert 20 <= frame < 120 and state["drawn"] >= 5, state
    # nothing written to the console (the player logs nothing when all is well)
    assert not [line for line in log.splitlines() if "CONSOLE" in line], log[-2000:]


def test_a_broken_page_is_seen_as_broken(chromium, page, tmp_path):
    # the checks above can fail: the same page with its frame data cut short
    text = page.read_text(encoding="utf-8")
    broken = tmp_path / "broken.html"
    broken.write_text(re.sub(r'(id="gaitkit-data">)\{', r"\1{{", text), encoding="utf-8")
    dom, _ = _browse(chromium, broken, tmp_path / "profile", "--dump-dom", budget_ms=500)
    state = _dom_state(dom)
    assert state["player"] == "loading" and state["drawn"] == 0
    assert "JSON" in state["errors"] or "Syntax" in state["errors"], state


def test_screenshot(chromium, page, tmp_path):
    from PIL import Image

    shot = tmp_path / "view.png"
    _browse(chromium, page, tmp_path / "profile", "--window-size=960,600",
            "--hide-scrollbars", f"--screenshot={shot}", budget_ms=1000)
    with Image.open(shot) as im:
        assert im.size == (960, 600)
        grey = np.asarray(im.convert("L"), dtype=np.float64)
    # the figures are drawn: dark strokes on the white page
    assert (grey < 128).mean() > 0.002 and grey.var() > 50.0
