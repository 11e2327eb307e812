"""The replay page and the evaluation report in headless Chromium (Debian's chromium and
chromedriver, driven by Selenium; no browser download): they load without console errors, draw,
and the slider moves the aircraft. Screenshots are kept in the test's output folder
(``$SKYSEP_SCREENSHOTS`` when set, else pytest's tmp_path). Skipped where Chromium is not
installed (``.ci/run`` installs it)."""

import os
import shutil
import time
from pathlib import Path

import pytest

CHROMIUM, DRIVER = shutil.which("chromium"), shutil.which("chromedriver")
pytestmark = pytest.mark.skipif(not (CHROMIUM and DRIVER), reason="needs Debian's chromium and chromium-driver")


@pytest.fixture(scope="module")
def browser():
    webdriver = pytest.importorskip("selenium.webdriver")
    from selenium.webdriver.chrome.service import Service

    o = webdriver.ChromeOptions()
    o.binary_location = CHROMIUM
    for a in (
        "--headless=new",
        "--no-sandbox",
        "--disable-gpu",
        "--disable-quic",
        "--no-first-run",
        "--disable-background-networking",
        "--disable-component-update",
        "--disable-sync",
        "--window-size=1400,900",
    ):
        o.add_argument(a)
    o.set_capability("goog:loggingPrefs", {"browser": "ALL"})
    d = webdriver.Chrome(service=Service(DRIVER), options=o)
    yield d
    d.quit()


@pytest.fixture(scope="module")
def run(tmp_path_factory):
    from skysep.jobs.evaluate import evaluate
    from skysep.jobs.generate import generate_set

    base = tmp_path_factory.mktemp("browser")
    generate_set("uav", base / "uav", count=30, agents=3, seed=3)
    evaluate(["none", "mvp", "dgn-uav"], base / "uav", base / "out")
    return base / "out"


def _shots(tmp_path) -> Path:
    d = Path(os.environ.get("SKYSEP_SCREENSHOTS", tmp_path))
    d.mkdir(parents=True, exist_ok=True)
    return d


def _errors(browser):
    return [e for e in browser.get_log("browser") if e["level"] == "SEVERE"]


def test_replay_page_loads_draws_and_the_slider_moves_the_aircraft(browser, run, tmp_path):
    page = sorted(run.glob("replay-dgn-uav-*.html"))[0]
    browser.get(page.as_uri())
    time.sleep(0.4)
    assert _errors(browser) == []
    painted = browser.execute_script(  # pixels that are not the background colour #15202b
        "const c=document.getElementById('cv'), d=c.getContext('2d').getImageData(0,0,c.width,c.height).data;"
        "let n=0; for (let i=0;i<d.length;i+=4) if (Math.abs(d[i]-21)+Math.abs(d[i+1]-32)+Math.abs(d[i+2]-43)>30) n++;"
        "return n;"
    )
    assert painted > 500  # aircraft, zones, data blocks, trails, graticule and the scale bar are drawn
    zone, scale, rpz = browser.execute_script(
        "const c=document.getElementById('cv'); return [+c.dataset.zone, +c.dataset.scale, D.rpz_nm]"
    )
    assert zone == pytest.approx(rpz / 2 * scale, rel=1e-3)  # circles of R/2: touching at the minimum
    timeline = browser.execute_script(
        "const c=document.getElementById('tl'), d=c.getContext('2d').getImageData(0,0,c.width,c.height).data;"
        "let n=0; for (let i=0;i<d.length;i+=4) if (d[i]>120||d[i+1]>120||d[i+2]>120) n++; return n;"
    )
    assert timeline > 300  # the separation timeline: a line per agent, the R line, the cursor, labels
    meta = browser.find_element("id", "meta").text
    assert "agents (in colour)" in meta and "minima: R =" in meta and "FL" not in meta
    assert browser.execute_script("return document.getElementById('cv').toDataURL('image/png').length") > 5000
    assert "attention" in browser.find_element("id", "legend").text  # a DGN page explains attention
    x0 = browser.execute_script(
        "return [document.getElementById('cv').dataset.x0, document.getElementById('cv').dataset.y0]"
    )
    browser.save_screenshot(str(_shots(tmp_path) / "replay-start.png"))
    browser.execute_script(
        "const s=document.getElementById('slider'); s.value=s.max; s.dispatchEvent(new Event('input'));"
    )
    time.sleep(0.2)
    x1 = browser.execute_script(
        "return [document.getElementById('cv').dataset.x0, document.getElementById('cv').dataset.y0]"
    )
    assert x1 != x0
    assert "decision" in browser.find_element("id", "clock").text
    assert "ft" in browser.find_element("id", "agents").text  # UAV levels in feet, not "FL 1.5"
    browser.save_screenshot(str(_shots(tmp_path) / "replay-end.png"))
    browser.find_element("id", "back").click()  # step back one decision
    t_back = float(browser.execute_script("return document.getElementById('cv').dataset.t"))
    assert t_back < float(browser.execute_script("return document.getElementById('slider').max"))
    browser.execute_script("const s=document.getElementById('slider'); s.value=0; s.dispatchEvent(new Event('input'));")
    browser.find_element("id", "play").click()
    time.sleep(0.6)
    assert float(browser.execute_script("return document.getElementById('cv').dataset.t")) > 0  # playing moves time
    assert _errors(browser) == []


def test_a_baseline_replay_does_not_explain_attention(browser, run, tmp_path):
    page = sorted(run.glob("replay-none-*.html"))[0]
    browser.get(page.as_uri())
    time.sleep(0.3)
    assert _errors(browser) == []
    assert "attention" not in browser.find_element("id", "legend").text
    browser.execute_script("document.getElementById('speed').value = '1'")
    browser.find_element("id", "play").click()
    time.sleep(1.0)
    t = float(browser.execute_script("return document.getElementById('cv').dataset.t"))
    assert 0.5 < t < 2.0  # "1x real time": a second of playback is a second of the episode


def test_evaluation_report_shows_every_figure(browser, run, tmp_path):
    browser.get((run / "index.html").as_uri())
    time.sleep(0.3)
    assert _errors(browser) == []
    imgs = browser.execute_script("return Array.from(document.images).map(i => [i.alt, i.naturalWidth])")
    assert len(imgs) >= 4 and all(w > 100 for _, w in imgs)  # embedded PNGs decoded
    assert "dgn-uav" in browser.find_element("tag name", "table").text
    browser.save_screenshot(str(_shots(tmp_path) / "report.png"))


def test_complexity_page_shows_its_map_and_figures(browser, tmp_path):
    from skysep.jobs.complexity import ComplexityConfig, run_complexity

    run_complexity(ComplexityConfig(source="synthetic", out=str(tmp_path / "cx"), seed=1))
    browser.get((tmp_path / "cx" / "index.html").as_uri())
    time.sleep(0.4)
    assert _errors(browser) == []
    imgs = browser.execute_script("return Array.from(document.images).map(i => [i.src, i.naturalWidth])")
    assert len(imgs) == 7 and all(w > 500 for _, w in imgs) and imgs[0][0].endswith("map.png")
    assert "Nearest-neighbour degree" in browser.find_element("tag name", "table").text
    browser.save_screenshot(str(_shots(tmp_path) / "complexity.png"))
