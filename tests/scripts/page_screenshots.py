"""Screenshots of each shipped study's report.html for the docs:
``python tests/scripts/page_screenshots.py [OUT_DIR]`` (default docs/).

Runs the paper campaign and each shipped study at a budget of a few minutes in all
(``BUDGETS``) into a temporary folder, opens each run's page in Debian's headless chromium
(selenium; ``apt-get install chromium chromium-driver``), scrolls to the study kind's section
and saves the view as ``report-NAME.png`` (the Pareto page also with a design selected:
``report-pareto-histories.png``); prints each page's size and build time (the
``report`` command on the finished folder). Not a test (pytest collects only ``test_*.py``).
"""
from __future__ import annotations

import shutil
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]
sys.path.insert(0, str(ROOT))

BUDGETS = {
    "paper": ["--swarm-size", "20", "--iterations", "15"],
    "robust": ["run", "robust", "--swarm-size", "10", "--iterations", "6"],
    "pareto": ["run", "pareto", "--swarm-size", "40", "--iterations", "15"],
    "sensitivity": ["run", "sensitivity", "--swarm-size", "32"],
    "seat-sweep": ["run", "seat-sweep"],
}
#: The heading the screenshot starts at, per study (its kind's section).
SECTION = {"paper": "Time-histories", "robust": "Every-measure-per-scenario",
           "pareto": "Pareto-front", "sensitivity": "Sensitivity", "seat-sweep": "Sweep"}
#: The Pareto page's heading above a selected design's time histories (a second view).
HISTORIES = "Time-histories-of-a-selected-design"


def _browser():
    from selenium import webdriver
    from selenium.webdriver.chrome.service import Service
    options = webdriver.ChromeOptions()
    options.binary_location = shutil.which("chromium")
    for arg in ("--headless=new", "--no-sandbox", "--disable-gpu", "--hide-scrollbars",
                "--window-size=1280,1000", "--host-resolver-rules=MAP * ~NOTFOUND"):
        options.add_argument(arg)
    return webdriver.Chrome(service=Service(shutil.which("chromedriver")), options=options)


def main(out: str = str(ROOT / "docs")) -> None:
    from selenium.webdriver.support.ui import WebDriverWait
    from optimizer.__main__ import main as optimizer
    out = Path(out)
    work = Path(tempfile.mkdtemp(prefix="page-shots-"))
    browser = _browser()
    try:
        for name, args in BUDGETS.items():
            assert optimizer([*args, "--out", str(work / name), "--quiet"]) == 0
            [run_dir] = (work / name).iterdir()
            t0 = time.perf_counter()
            assert optimizer(["report", str(run_dir)]) == 0
            took = time.perf_counter() - t0
            page = run_dir / "report.html"
            browser.get(page.as_uri())
            WebDriverWait(browser, 120).until(lambda d: d.execute_script(
                "var g=document.querySelectorAll('.js-plotly-plot');return g.length>0&&"
                "Array.prototype.every.call(g,function(x){return x._fullLayout&&"
                "x.querySelector('svg.main-svg');});"))
            browser.execute_script("document.getElementById(arguments[0]).scrollIntoView();",
                                   SECTION[name])
            time.sleep(0.5)  # the scroll settles before the frame is taken
            shot = out / f"report-{name}.png"
            browser.save_screenshot(str(shot))
            print(f"{name}: {page.stat().st_size / 1e6:.2f} MB page, report in {took:.1f} s; "
                  f"{shot}")
            if name == "pareto":  # a design selected: its time histories beside the knee's
                browser.execute_script(
                    "var rows=document.querySelectorAll('#table-front tbody tr');"
                    "var r=Array.prototype.find.call(rows,function(r){"
                    "return r.children[1].dataset.value==='0.0';});r.click();"
                    "document.getElementById(arguments[0]).scrollIntoView();", HISTORIES)
                time.sleep(0.5)
                shot = out / "report-pareto-histories.png"
                browser.save_screenshot(str(shot))
                print(f"{name}: {shot}")
    finally:
        browser.quit()
        shutil.rmtree(work, ignore_errors=True)


if __name__ == "__main__":
    main(*sys.argv[1:])
