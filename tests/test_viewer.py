"""The viewer page: data embedded from the kinematics, and the page itself in a real headless Chromium."""

from __future__ import annotations

import json
import math
import os
import re
import shutil
from pathlib import Path

import numpy as np
import pytest

from linkage_micp.cli import main
from linkage_micp.errors import OptionsError
from linkage_micp.kinematics import crank_angles, simulate
from linkage_micp.linkage import Linkage
from linkage_micp.references import jansen
from linkage_micp.target import save_target
from linkage_micp.viewer import VIEW_STEPS, viewer_data, viewer_html, write_viewer

from test_plotting import LOCKED

SCREENSHOT = Path(__file__).resolve().parents[1] / "docs" / "images" / "viewer.png"
CHROMIUM = "/usr/bin/chromium"
SLIDER_ANGLES = (0.0, 97.5, 251.0)   # degrees, each a whole precomputed step (VIEW_STEPS = 720)


def _embedded(html: str) -> dict:
    match = re.search(r'<script type="application/json" id="linkage-data">(.*?)</script>', html, re.S)
    return json.loads(match.group(1))


def test_page_embeds_the_poses_of_simulate_and_the_target():
    linkage = jansen()
    target = simulate(linkage, 12).end_effector_path
    data = _embedded(viewer_html(linkage, target))
    assert data["steps"] == VIEW_STEPS
    np.testing.assert_array_equal(np.array(data["poses"]), simulate(linkage, crank_angles(VIEW_STEPS)).positions)
    np.testing.assert_array_equal(np.array(data["target"]), target)
    assert data["ids"][data["end_effector"]] == "foot"


def test_a_locking_linkage_leaves_its_unassembled_nodes_out():
    data = viewer_data(LOCKED, steps=360)
    sim = simulate(LOCKED, 360)
    missing = [[p is None for p in pose] for pose in data["poses"]]
    np.testing.assert_array_equal(np.array(missing), np.isnan(sim.positions[:, :, 0]))
    assert "locks at t = " in viewer_html(LOCKED, steps=360)
    with pytest.raises(OptionsError, match="steps must be an integer >= 2"):
        viewer_data(LOCKED, steps=1)


def test_node_ids_cannot_break_out_of_the_page():
    linkage = Linkage.from_json(jansen().to_json().replace('"pivot"', '"</script><b>x"'))
    html = viewer_html(linkage)
    assert "</script><b>" not in html
    assert _embedded(html)["ids"][1] == "</script><b>x"


def test_cli_view_writes_the_page(tmp_path, capsys):
    source = jansen().save(tmp_path / "jansen.json")
    target = save_target(tmp_path / "target.csv", simulate(jansen(), 16).end_effector_path)
    assert main(["view", str(source), str(target), "--out", str(tmp_path / "view.html")]) == 0
    assert len(_embedded((tmp_path / "view.html").read_text())["target"]) == 16


def _browser():
    """Playwright's Chromium launcher on Debian's Chromium; skipped (failed under CI) without one."""
    reason = None
    try:
        from playwright.sync_api import sync_playwright
    except ImportError:
        reason = "playwright is not installed (pip install playwright)"
    if reason is None and not (Path(CHROMIUM).exists() or shutil.which("chromium")):
        reason = f"no Chromium at {CHROMIUM} (apt-get install -y chromium)"
    if reason is not None:
        if os.environ.get("CI") == "true":
            pytest.fail(f"the viewer's browser test needs a browser under CI: {reason}")
        pytest.skip(reason)
    return sync_playwright


def test_page_in_headless_chromium_moves_the_end_effector_where_the_kinematics_puts_it(tmp_path):
    sync_playwright = _browser()
    linkage = jansen()
    page_file = write_viewer(linkage, tmp_path / "view.html", simulate(linkage, 24).end_effector_path,
                             title="Jansen's linkage")
    size = float(np.ptp(simulate(linkage, 360).positions.reshape(-1, 2), axis=0).max())
    errors: list[str] = []
    foreign: list[str] = []
    with sync_playwright() as p:
        browser = p.chromium.launch(executable_path=CHROMIUM if Path(CHROMIUM).exists() else shutil.which("chromium"))
        try:
            page = browser.new_page(viewport={"width": 1100, "height": 820})
            page.on("console", lambda m: errors.append(m.text) if m.type == "error" else None)
            page.on("pageerror", lambda exc: errors.append(str(exc)))
            page.on("request", lambda r: foreign.append(r.url) if not r.url.startswith("file:") else None)
            page.goto(page_file.as_uri())
            page.wait_for_selector("#end-effector")
            effector = page.locator("#end-effector")
            for degrees in SLIDER_ANGLES:
                page.locator("#angle").fill(str(degrees))
                shown = np.array([float(effector.get_attribute("cx")), float(effector.get_attribute("cy"))])
                expected = simulate(linkage, [math.radians(degrees)]).end_effector_path[0]
                assert np.max(np.abs(shown - expected)) <= 1e-6 * size, degrees
            # between two steps the page interpolates: 97.7 deg is 0.4 of the way from 97.5 to 98
            page.locator("#angle").fill("97.7")
            shown = np.array([float(effector.get_attribute("cx")), float(effector.get_attribute("cy"))])
            a, b = simulate(linkage, np.radians([97.5, 98.0])).end_effector_path
            np.testing.assert_allclose(shown, a + 0.4 * (b - a), atol=1e-9 * size)
            assert "97.7" in page.locator("#readout").inner_text()
            page.locator("#angle").fill("230")
            SCREENSHOT.parent.mkdir(parents=True, exist_ok=True)
            page.screenshot(path=str(SCREENSHOT), full_page=True)
        finally:
            browser.close()
    assert errors == []
    assert foreign == []
    assert SCREENSHOT.stat().st_size > 10_000


@pytest.mark.parametrize("ci, outcome", [("true", pytest.fail.Exception), ("", pytest.skip.Exception)])
def test_without_chromium_the_browser_test_skips_but_fails_under_ci(monkeypatch, ci, outcome):
    monkeypatch.setattr(f"{__name__}.CHROMIUM", "/nonexistent/chromium")
    monkeypatch.setattr(shutil, "which", lambda name: None)
    monkeypatch.setenv("CI", ci)
    with pytest.raises(outcome, match="chromium|Chromium|playwright"):
        _browser()
