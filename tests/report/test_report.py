import re
import shutil

import numpy as np
import pytest

from motion4d.cli import run
from motion4d.report import build_report

CHROMIUM = shutil.which("chromium") or shutil.which("chromium-browser")


@pytest.fixture(scope="module")
def page(run_dir, tmp_path_factory):
    out = tmp_path_factory.mktemp("report") / "report.html"
    build_report(run_dir, out)
    return out


def test_every_section_is_drawn(page):
    text = page.read_text()
    for title in (
        "optical flow",
        "feature tracks",
        "motion segments",
        "4D models",
        "benchmark tables",
    ):
        assert f"<h2>{title}</h2>" in text
    assert text.count("<video") == 4  # two flow folders, tracks, segment overlay
    # the root flows are 0.5 px off the ground truth in u and v
    assert f"<td>{0.5 * np.sqrt(2):.3f}</td>" in text
    assert "<td>ours</td><td>0.1</td>" in text


def test_page_is_self_contained(page):
    text = page.read_text()
    markup = re.sub(r"<script>.*?</script>", "", text, flags=re.S)
    assert not re.search(r'(src|href)="(https?:)?//', markup)
    assert "Plotly" in text  # plotly.js inlined


def test_errors(tmp_path, capsys):
    assert run(["report", str(tmp_path), "-o", str(tmp_path / "r.html")]) == 2
    assert "nothing to report" in capsys.readouterr().err
    assert not (tmp_path / "r.html").exists()
    assert run(["report", str(tmp_path / "missing"), "-o", str(tmp_path / "r.html")]) == 2


@pytest.mark.skipif(CHROMIUM is None, reason="no Chromium installed")
def test_page_in_a_real_browser(page, tmp_path):
    sync_api = pytest.importorskip("playwright.sync_api")
    with sync_api.sync_playwright() as p:
        browser = p.chromium.launch(
            executable_path=CHROMIUM,
            args=[
                "--no-sandbox",
                "--disable-gpu",
                "--disable-background-networking",
                "--disable-component-update",
                "--disable-sync",
                "--no-first-run",
                "--use-angle=swiftshader",
                "--enable-unsafe-swiftshader",
            ],
        )
        try:
            tab = browser.new_page(viewport={"width": 1200, "height": 900})
            errors = []
            tab.on("console", lambda m: errors.append(m.text) if m.type == "error" else None)
            tab.on("pageerror", lambda e: errors.append(str(e)))
            remote = []
            tab.on("request", lambda r: remote.append(r.url) if r.url.startswith("http") else None)
            tab.goto(page.as_uri())
            tab.wait_for_load_state("load")
            played = tab.evaluate(
                """async () => Promise.all(Array.from(document.querySelectorAll('video'))
                   .map(async v => { v.muted = true; await v.play();
                     // a loaded machine may take a while to decode: wait until the
                     // video advances, for at most 15 s
                     for (let i = 0; i < 150 && v.currentTime === 0; i++)
                       await new Promise(r => setTimeout(r, 100));
                     return [v.error === null, v.readyState, v.currentTime]; }))"""
            )
            assert errors == []
            assert remote == []  # nothing fetched from the network
            assert len(played) == 4
            for ok, state, current in played:
                assert ok and state >= 2 and current > 0
            view = tab.locator("#fourd .js-plotly-plot").first
            view.scroll_into_view_if_needed()
            import cv2

            shot = tmp_path / "fourd.png"
            # the WebGL scene drew points: many pixels differ from the background colour
            # (polled for at most 15 s, as a loaded machine may draw late)
            for _ in range(10):
                tab.wait_for_timeout(1500)
                view.screenshot(path=str(shot))
                img = cv2.imread(str(shot))
                drawn = np.abs(img.astype(int) - img[2, 2].astype(int)).sum(axis=2) > 60
                if drawn.mean() > 0.002:
                    break
            assert drawn.mean() > 0.002
            assert tab.locator("#fourd canvas").count() >= 1
        finally:
            browser.close()
