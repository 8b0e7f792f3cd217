"""The offline demo (``workbench record``) of each benchmark part: one HTML file, within the size
budget, whose embedded recording holds the robot phase at >= 30 frames/s, and which renders and
plays in Chromium with the network blocked (only the file itself and data:/blob: URLs load)."""

from __future__ import annotations

import base64
import io
import re
import shutil
from pathlib import Path

import numpy as np
import pytest

from workbench.catalog import BENCHMARK_NAMES
from workbench.cli import main

CHROMIUM = Path("/usr/bin/chromium")
MAX_DEMO_MB = 20.0


def embedded_recording(html: str) -> dict:
    """The recording inside a demo file: viser's zstd'd msgpack (durationSeconds, messages)."""
    import msgspec
    import zstandard

    data = base64.b64decode(re.search(r'__VISER_EMBED_DATA__="([^"]+)"', html).group(1))
    inner = zstandard.ZstdDecompressor().stream_reader(io.BytesIO(data[8:])).read()
    n = int.from_bytes(inner[:8], "little")
    return msgspec.msgpack.decode(inner[8 : 8 + n])


@pytest.fixture(scope="module", params=BENCHMARK_NAMES)
def demo_file(request, tmp_path_factory) -> Path:
    out = tmp_path_factory.mktemp("demo") / f"{request.param}-demo.html"
    assert main(["record", request.param, "--out", str(out)]) == 0
    return out


def test_record_refuses_a_non_html_name(tmp_path, capsys):
    assert main(["record", "rotary", "--out", str(tmp_path / "demo.txt")]) == 2
    assert "HTML file" in capsys.readouterr().err


def test_demo_is_one_file_within_budget_with_30_fps_of_poses(demo_file):
    html = demo_file.read_text()
    assert demo_file.stat().st_size <= MAX_DEMO_MB * 1e6
    # No external resources: no script or stylesheet is loaded from anywhere.
    assert not re.search(r'<(script|link)[^>]+(src|href)="(https?:)?//', html)
    rec = embedded_recording(html)
    times = np.array([t for t, _ in rec["messages"]])
    assert rec["durationSeconds"] > 10.0 and np.all(np.diff(times) >= 0)
    # The robot phase: the housing (the scanner's frame) moves at every recorded frame.
    scanner_times = np.unique([t for t, m in rec["messages"]
                               if m.get("name") == "/scanner" and m.get("type") == "SetPositionMessage"])
    assert len(scanner_times) > 100
    gaps = np.diff(scanner_times)
    assert np.median(gaps) <= 1.0 / 30.0 + 1e-6, f"median pose interval {np.median(gaps):.3f} s"
    # The labels (title and figures), the regions, the cloud and the coverage mesh are recorded.
    names = {m.get("name") for _, m in rec["messages"]}
    assert {"/demo/title", "/demo/figures", "/part/regions/0", "/cloud/0", "/part/mesh"} <= names
    figures = next(m for _, m in rec["messages"] if m.get("name") == "/demo/figures")
    text = str(figures)
    for word in ("regions", "scan lines", "path", "cycle time", "coverage"):
        assert word in text


@pytest.mark.skipif(not CHROMIUM.exists() or shutil.which("chromium") is None, reason="no /usr/bin/chromium")
def test_demo_renders_and_plays_offline(demo_file, tmp_path):
    sync_api = pytest.importorskip("playwright.sync_api")
    from PIL import Image

    url = demo_file.resolve().as_uri()
    blocked: list[str] = []

    def only_the_file(route):
        u = route.request.url
        if u == url or u.startswith(("data:", "blob:")):
            route.continue_()
        else:
            blocked.append(u)
            route.abort()

    with sync_api.sync_playwright() as p:
        browser = p.chromium.launch(executable_path=str(CHROMIUM), headless=True,
                                    args=["--no-sandbox", "--disable-gpu"])
        try:
            page = browser.new_page(viewport={"width": 800, "height": 560})
            page.route("**/*", only_the_file)
            page.goto(url)
            page.locator("canvas").first.wait_for(timeout=60_000)
            page.wait_for_timeout(4_000)
            first = tmp_path / "first.png"
            page.screenshot(path=str(first))
            page.wait_for_timeout(8_000)
            second = tmp_path / "second.png"
            page.screenshot(path=str(second))
        finally:
            browser.close()
    a = np.asarray(Image.open(first).convert("L"), dtype=float)
    b = np.asarray(Image.open(second).convert("L"), dtype=float)
    assert blocked == [], f"the demo asked the network for {blocked[:3]}"
    assert a.std() > 10.0, "the first screenshot is blank"
    assert np.mean(np.abs(a - b) > 8) > 0.002, "the demo does not play: two screenshots 8 s apart are the same"


def test_save_demo_button_downloads_the_plan_shown(make_app):
    app = make_app("rotary")
    app.controls.save_demo.value = True  # a click (in-process: the callback runs now)
    name, data = app.downloads[-1]
    assert name == "rotary-demo.html"
    rec = embedded_recording(data.decode())
    names = {m.get("name") for _, m in rec["messages"]}
    assert {"/demo/title", "/scanner", "/cloud/0"} <= names
    assert app.errors == []
