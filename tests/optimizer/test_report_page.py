"""report.html and ``python -m optimizer report``: the page of every shipped study opened in
a real browser (Debian's chromium through selenium, headless, offline), and the command that
rebuilds a run folder's report from the folder alone.

In the browser: every plot rendered (its SVG), no console error, no request but the page's
own file, a hover or a click shows the design's values, and every table number that names
its place in result.json (``data-src``) equals the value there.
"""
from __future__ import annotations

import hashlib
import json
import shutil
from pathlib import Path

import pytest

from optimizer.__main__ import main
from optimizer.errors import RunFolderError

#: The shipped studies at small budgets (as tests/same_outputs.py runs them).
STUDIES = {
    "paper": ["--swarm-size", "6", "--iterations", "3"],
    "robust": ["run", "robust", "--swarm-size", "6", "--iterations", "2"],
    "pareto": ["run", "pareto", "--swarm-size", "12", "--iterations", "4"],
    "sensitivity": ["run", "sensitivity", "--swarm-size", "8"],
    "seat-sweep": ["run", "seat-sweep", "--swarm-size", "4"],
    "calibrate": ["run", "calibrate", "--swarm-size", "1", "--iterations", "8"],
}
#: What the run folder's human-readable files are (rewritten by ``report``).
REPORT_FILES = ("report.md", "report.html")


def _run(args, out: Path, fmu: Path) -> Path:
    before = set(out.iterdir()) if out.exists() else set()
    assert main([*args, "--fmu", str(fmu), "--out", str(out), "--quiet", "--workers", "2"]) == 0
    [run_dir] = set(out.iterdir()) - before
    return run_dir


def _digests(run_dir: Path) -> dict[str, str]:
    return {p.name: hashlib.sha256(p.read_bytes()).hexdigest() for p in sorted(run_dir.iterdir())
            if p.name != "lock"}


@pytest.fixture(scope="module")
def paper_run(fmu_path, tmp_path_factory) -> Path:
    return _run(STUDIES["paper"], tmp_path_factory.mktemp("paper"), fmu_path)


def test_report_on_a_copied_folder_writes_the_same_bytes(paper_run, tmp_path, capsys):
    """report.md, the PNGs and report.html: the run's own bytes again, in another
    directory, without the FMU (its path in the folder points nowhere)."""
    before = _digests(paper_run)
    assert {"report.html", "signals.json", "accelerations.png", "convergence.png"} <= set(before)
    copy = tmp_path / "elsewhere" / paper_run.name
    shutil.copytree(paper_run, copy)
    for name in (*REPORT_FILES, "accelerations.png", "displacements.png", "convergence.png"):
        (copy / name).unlink()
    assert main(["report", str(copy)]) == 0
    assert f"written in {copy}" in capsys.readouterr().out
    assert _digests(copy) == before


def test_a_page_is_one_file_that_loads_nothing(paper_run):
    page = (paper_run / "report.html").read_text()
    assert page.count("<script") == page.count("</script>")
    # plotly.js once, and no address it would fetch from
    assert page.count("plotly.js v") <= 2 and "cdn.plot.ly" not in page.split("</head>", 1)[1]
    assert '<script src=' not in page
    # it links the folder's files for a reader (not the resumable state, not itself)
    listed = {f.name for f in paper_run.iterdir() if f.suffix in (".csv", ".png", ".ssv", ".ssp")
              or f.name in ("report.md", "result.json", "signals.json")}
    assert {"best.ssv", "evaluations.csv", "convergence.png"} <= listed
    for name in listed:
        assert f'<a href="{name}">' in page, name
    for name in ("checkpoint.json", "evaluations.jsonl", "lock", "report.html"):
        assert f'<a href="{name}">' not in page


@pytest.mark.parametrize("damage, message", [
    ("missing", "does not exist"),
    ("no-checkpoint", "has no checkpoint.json"),
    ("unfinished", "holds an unfinished run (no result.json): finish it first with python -m "
                   "optimizer resume"),
    ("edited-result", "is damaged: result.json is not this run's result"),
    ("bad-signals", "is damaged: signals.json is not readable JSON"),
    ("edited-record", "is damaged:"),
])
def test_report_refuses_what_is_not_a_finished_run_folder(paper_run, tmp_path, capsys, damage,
                                                         message):
    folder = tmp_path / "run"
    shutil.copytree(paper_run, folder)
    if damage == "missing":
        folder = tmp_path / "nothing"
    elif damage == "no-checkpoint":
        (folder / "checkpoint.json").unlink()
    elif damage == "unfinished":
        (folder / "result.json").unlink()
    elif damage == "edited-result":
        data = json.loads((folder / "result.json").read_text())
        data["best"]["objective"] *= 0.5
        (folder / "result.json").write_text(json.dumps(data))
    elif damage == "bad-signals":
        (folder / "signals.json").write_text("{")
    elif damage == "edited-record":
        lines = (folder / "evaluations.jsonl").read_text().splitlines(keepends=True)
        lines[2] = lines[2].replace('"objective": ', '"objective": 1')
        (folder / "evaluations.jsonl").write_text("".join(lines))
    before = {p.name: p.read_bytes() for p in folder.iterdir()} if folder.exists() else {}
    # a run folder refused, not a config: its own exit code
    assert main(["report", str(folder)]) == RunFolderError.exit_code == 3
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and err.startswith("error: ") and message in err, err
    if damage != "missing":  # nothing of the report is rewritten from a refused folder
        after = {p.name: p.read_bytes() for p in folder.iterdir()}
        assert {n: after[n] for n in REPORT_FILES if n in before} == \
            {n: before[n] for n in REPORT_FILES if n in before}


def test_report_takes_one_folder_and_no_flags(capsys):
    assert main(["report"]) == 2
    assert main(["report", "--seed", "3", "x"]) == 2
    err = capsys.readouterr().err
    assert "report takes exactly one run folder" in err
    assert "--seed does not apply to report" in err


# -- in the browser ---------------------------------------------------------------------------

@pytest.fixture(scope="module")
def pareto_run(fmu_path, tmp_path_factory) -> Path:
    return _run(STUDIES["pareto"], tmp_path_factory.mktemp("pareto"), fmu_path)


@pytest.fixture(scope="module")
def study_runs(fmu_path, tmp_path_factory, paper_run, pareto_run) -> dict[str, Path]:
    """One run of each shipped study; the paper's and the Pareto study's are ``paper_run``
    and ``pareto_run`` (the same commands), which every test here only reads or copies."""
    out = tmp_path_factory.mktemp("studies")
    shared = {"paper": paper_run, "pareto": pareto_run}
    return {name: shared[name] if name in shared else _run(args, out / name, fmu_path)
            for name, args in STUDIES.items()}


@pytest.fixture(scope="module")
def browser():
    """Headless chromium; every host name resolves to nothing, so a page that fetched
    anything would show it (a failed request is a console error)."""
    selenium = pytest.importorskip("selenium")
    from selenium import webdriver
    from selenium.webdriver.chrome.service import Service
    chromium, driver = shutil.which("chromium"), shutil.which("chromedriver")
    if not (chromium and driver):
        pytest.skip("needs Debian's chromium and chromium-driver (apt-get install chromium "
                    "chromium-driver)")
    assert selenium
    options = webdriver.ChromeOptions()
    options.binary_location = chromium
    for arg in ("--headless=new", "--no-sandbox", "--disable-gpu", "--disable-dev-shm-usage",
                "--window-size=1300,1000", "--host-resolver-rules=MAP * ~NOTFOUND"):
        options.add_argument(arg)
    options.set_capability("goog:loggingPrefs", {"browser": "ALL"})
    d = webdriver.Chrome(service=Service(driver), options=options)
    d.set_page_load_timeout(120)
    yield d
    d.quit()


def _open(browser, page: Path) -> list:
    """Load ``page`` and wait until every plotly div has drawn; returns the plot divs."""
    from selenium.webdriver.support.ui import WebDriverWait
    browser.get(page.as_uri())
    WebDriverWait(browser, 120).until(lambda d: d.execute_script(
        "var g=document.querySelectorAll('.js-plotly-plot');return g.length>0&&"
        "Array.prototype.every.call(g,function(x){return x._fullLayout&&"
        "x.querySelector('svg.main-svg');});"))
    return browser.find_elements("css selector", ".js-plotly-plot")


def _at(data, path):
    for k in path:
        data = data[k]
    return data


def _hover_text(browser, fid: str, curve: int, point: int) -> str:
    """Hover point ``point`` of trace ``curve`` the way plotly does under the mouse."""
    from selenium.webdriver.support.ui import WebDriverWait
    browser.execute_script("Plotly.Fx.hover(document.getElementById(arguments[0]),"
                           "[{curveNumber:arguments[1],pointNumber:arguments[2]}]);",
                           fid, curve, point)
    return WebDriverWait(browser, 30).until(lambda d: d.execute_script(
        "var h=document.getElementById(arguments[0]).querySelector('.hoverlayer');"
        "return h&&h.textContent;", fid))


@pytest.mark.browser
@pytest.mark.parametrize("study", list(STUDIES))
def test_every_shipped_page_renders_offline_and_shows_result_jsons_numbers(
        study, study_runs, browser):
    run_dir = study_runs[study]
    data = json.loads((run_dir / "result.json").read_text())
    plots = _open(browser, run_dir / "report.html")
    page = (run_dir / "report.html").read_text()
    assert len(plots) == page.count('class="plotly-graph-div"') > 0
    # every trace shown drew: plotly gives each a group in the SVG (a menu hides the rest)
    drawn = browser.execute_script(
        "return Array.prototype.map.call(document.querySelectorAll('.js-plotly-plot'),"
        "function(g){return [g._fullData.filter(function(t){return t.visible===true;})"
        ".length,g.querySelectorAll('.trace').length];});")
    assert all(n > 0 and shown >= n for n, shown in drawn), drawn
    logs = [e for e in browser.get_log("browser") if e["level"] in ("SEVERE", "WARNING")]
    assert not logs, logs
    fetched = browser.execute_script(
        "return performance.getEntriesByType('resource').map(function(e){return e.name;});")
    assert all(u.startswith(("file:", "data:", "blob:")) for u in fetched), fetched
    # the numbers the tables take from result.json are its values, exactly
    cells = browser.execute_script(
        "return Array.prototype.map.call(document.querySelectorAll('td[data-src]'),"
        "function(td){return [td.dataset.src,td.dataset.value||null,td.textContent];});")
    assert len(cells) >= 10
    for src, value, text in cells:
        expected = _at(data, json.loads(src))
        if isinstance(expected, bool):
            assert text == ("yes" if expected else "no"), (src, text)
        else:
            assert float(value) == float(expected), (src, value, expected)
            assert text == f"{float(expected):.6g}", (src, text)
    # a hover shows the values of a point, as result.json holds them
    for fid, check in _HOVERS[study](data):
        x, y = browser.execute_script("var t=document.getElementById(arguments[0])._fullData[0];"
                                      "return [Array.from(t.x)[0], Array.from(t.y)[0]];", fid)
        text = _hover_text(browser, fid, 0, 0)
        check(x, y, text)


def _convergence(data):
    def check(x, y, text):
        assert x == 0 and y == data["history"][0]["best"] and f"best F = {y:.6g}" in text
    return [("fig-convergence", check)]


def _per_scenario(data):
    def check(x, y, text):
        assert y == data["baseline"]["metrics"][f"{x}.a_p_w_rms"] and f"{y:.6g}" in text
    return [("fig-per-scenario", check)]


def _front(data):
    def check(x, y, text):
        d = data["front"][0]
        assert (x, y) == tuple(d["objectives"][:2]) and "front index 0" in text
        assert all(f"{n} = {v:.6g}" in text for n, v in d["design"].items())
    return [("fig-pareto", check)]


def _sobol(data):
    def check(x, y, text):
        first = data["sensitivity"]["a_p_w_rms"]
        assert x == "k_sf" and y == first["S1"][0] and f"S1 = {y:.3f}" in text
    return [("fig-sobol", check)]


def _fit(data):
    """The first measured sample of the bump record, as the shipped CSV holds it."""
    from importlib import resources
    rows = [r for r in resources.files("optimizer").joinpath(
        "studies", "calibrate", "bump.csv").read_text().splitlines() if not r.startswith("#")]
    assert rows[0].split(",")[:2] == ["time", "seat_acc"]
    t0, a0 = map(float, rows[1].split(",")[:2])

    def check(x, y, text):
        assert (x, y) == (t0, a0), (x, y)
        # plotly's label: "measured(t, a)", a to its default 8 significant digits
        assert text.startswith("measured("), text
        shown = [float(v) for v in text[len("measured("):].rstrip(")").split(",")]
        assert shown[0] == t0 and abs(shown[1] / a0 - 1) < 1e-7, text
    return [("fig-fit-bump", check)]


def _sweep(data):
    def check(x, y, text):
        assert f"k_p = {x:.6g}" in text and f"c_p = {y:.6g}" in text
    return [("fig-sweep", check)]


_HOVERS = {"paper": _convergence, "robust": lambda d: _convergence(d) + _per_scenario(d),
           "pareto": _front, "sensitivity": _sobol, "seat-sweep": _sweep, "calibrate": _fit}


@pytest.mark.browser
def test_clicking_a_pareto_point_selects_its_design(study_runs, browser):
    """A real click on a front point (at its pixel): the panel shows that design and its
    table row is marked; its values are result.json's front's."""
    from selenium.webdriver.support.ui import WebDriverWait
    run_dir = study_runs["pareto"]
    data = json.loads((run_dir / "result.json").read_text())
    _open(browser, run_dir / "report.html")
    fid = "fig-pareto"
    i = len(data["front"]) // 2
    _click_front_point(browser, fid, i)
    box = WebDriverWait(browser, 30).until(lambda d: d.find_element(
        "id", "pareto-selected") if "Selected" in d.find_element(
        "id", "pareto-selected").text else False)
    text = box.text
    [picked] = [int(s.split()[2]) for s in text.splitlines() if s.startswith("front index")]
    d = data["front"][picked]
    for name, v in d["design"].items():
        assert f"{name} = {v:.6g}" in text
    for m, v in d["metrics"].items():
        assert f"{m} = {v:.6g}" in text
    marked = browser.find_elements("css selector", "tr.selected")
    assert [r.get_attribute("data-index") for r in marked] == [str(picked)]
    # the point clicked is the one under the pointer, or one as close to it
    xs = browser.execute_script("return Array.from(document.getElementById(arguments[0])"
                                "._fullData[0].x);", fid)
    assert abs(xs[picked] - xs[i]) <= 0.05 * (max(xs) - min(xs) or 1)


def _click_front_point(browser, fid: str, i: int) -> None:
    """A real mouse click at front point ``i``'s pixel (from the axes plotly drew)."""
    from selenium.webdriver.common.action_chains import ActionChains
    px, py = browser.execute_script(
        "var gd=document.getElementById(arguments[0]),t=gd._fullData[0],L=gd._fullLayout;"
        "var xa=L.xaxis,ya=L.yaxis,x=Array.from(t.x),y=Array.from(t.y);"
        "return [xa._offset+xa.l2p(x[arguments[1]]),ya._offset+ya.l2p(y[arguments[1]])];",
        fid, i)
    svg = browser.find_element("css selector", f"#{fid} .main-svg")
    origin = svg.rect
    ActionChains(browser).move_to_element_with_offset(
        svg, int(px - origin["width"] / 2), int(py - origin["height"] / 2)).click().perform()


def _selected_traces(browser, wait_for: str) -> list[dict]:
    """The time-history panel's traces named ``wait_for`` once drawn (x, y, visible)."""
    from selenium.webdriver.support.ui import WebDriverWait
    return WebDriverWait(browser, 30).until(lambda d: d.execute_script(
        "var n=arguments[0],gd=document.getElementById('fig-pareto-histories');"
        "var t=gd._fullData.filter(function(t){return t.name===n;});"
        "return t.length?t.map(function(t){return {x:Array.from(t.x),y:Array.from(t.y),"
        "visible:t.visible};}):false;", wait_for))


def _sig(v: float, digits: int) -> float:
    return float(f"{v:.{digits}g}")


@pytest.mark.browser
def test_selecting_a_front_design_draws_its_recorded_time_histories(study_runs, browser):
    """A real click on a front point, then on another design's table row: the time-history
    panel draws that design's traces beside the knee's, each value one front_signals.json
    recorded for it (read here as plain JSON), rounded as the page says, peaks kept."""
    run_dir = study_runs["pareto"]
    data = json.loads((run_dir / "result.json").read_text())
    recorded = json.loads((run_dir / "front_signals.json").read_text())
    outputs, knee = recorded["outputs"], data["knee"]
    assert outputs == ["a_p_w", "DLC_r", "susp_defl_f"]  # the objectives' outputs
    assert len(recorded["front"]) == len(data["front"]) and recorded["points"] == 300
    # a front design sampled every 16 ms (10 s at 1 ms, about twice the envelope's 300)
    assert recorded["interval"] == 0.016 and "sampled every 16 ms" in \
        (run_dir / "report.html").read_text()
    page = (run_dir / "report.html").read_text()
    assert "simulated at the end of the run" in page
    _open(browser, run_dir / "report.html")
    knee_name = f"knee (front index {knee})"
    before = _selected_traces(browser, knee_name)
    assert len(before) == len(outputs) and all(t["visible"] is True for t in before)
    # the knee's traces hold its own samples (every one, or a 2000-sample envelope of them)
    for t, o in zip(before, outputs):
        samples = dict(zip(recorded["knee"]["time"], recorded["knee"][o]))
        assert len(samples) == 10001 and 1000 < len(t["x"]) <= 2000
        assert all(samples[x] == y for x, y in zip(t["x"], t["y"]))
        assert max(t["y"]) == max(samples.values()) and min(t["y"]) == min(samples.values())

    def check(i: int) -> None:
        name = f"front index {i}"
        traces = _selected_traces(browser, name)
        assert len(traces) == len(outputs), traces
        mine = recorded["front"][i]
        for t, o in zip(traces, outputs):
            assert t["visible"] is True and 100 < len(t["x"]) <= 300, (o, len(t["x"]))
            shown = {_sig(x, 6): v for x, v in zip(mine["time"], mine[o])}
            assert all(_sig(shown[x], 4) == y for x, y in zip(t["x"], t["y"])), o
            # its peaks: the largest and smallest recorded values, rounded
            assert max(t["y"]) == _sig(max(mine[o]), 4)
            assert min(t["y"]) == _sig(min(mine[o]), 4)
        # the knee's traces are still drawn beside it
        assert len(_selected_traces(browser, knee_name)) == len(outputs)

    i = next(j for j in (len(data["front"]) // 2, 0, 1) if j != knee)
    _click_front_point(browser, "fig-pareto", i)
    from selenium.webdriver.support.ui import WebDriverWait
    picked = WebDriverWait(browser, 30).until(lambda d: d.execute_script(
        "var r=document.querySelector('tr.selected');return r&&parseInt(r.dataset.index);"))
    check(picked)
    # a click on another design's row selects that design
    other = next(j for j in range(len(data["front"])) if j not in (picked, knee))
    browser.find_element("css selector", f'tr[data-index="{other}"] td').click()
    check(other)
    assert [r.get_attribute("data-index") for r in
            browser.find_elements("css selector", "tr.selected")] == [str(other)]
    logs = [e for e in browser.get_log("browser") if e["level"] in ("SEVERE", "WARNING")]
    assert not logs, logs


def test_report_on_a_copied_pareto_folder_writes_the_same_bytes(pareto_run, tmp_path):
    """The Pareto page with its front's time histories comes from the folder alone."""
    run_dir = pareto_run
    before = _digests(run_dir)
    assert "front_signals.json" in before
    copy = tmp_path / "elsewhere" / run_dir.name
    shutil.copytree(run_dir, copy)
    for name in (*REPORT_FILES, "pareto.png", "hypervolume.png"):
        (copy / name).unlink()
    assert main(["report", str(copy)]) == 0
    assert _digests(copy) == before


def test_report_refuses_a_damaged_front_signals_json(pareto_run, tmp_path, capsys):
    run_dir = pareto_run
    copy = tmp_path / run_dir.name
    shutil.copytree(run_dir, copy)
    data = json.loads((copy / "front_signals.json").read_text())
    data["front"][0]["a_p_w"] = data["front"][0]["a_p_w"][:-1]
    (copy / "front_signals.json").write_text(json.dumps(data))
    page = (copy / "report.html").read_bytes()
    assert main(["report", str(copy)]) == 3
    err = capsys.readouterr().err.strip()
    assert err.count("\n") == 0 and "front_signals.json" in err and "differ in length" in err
    assert (copy / "report.html").read_bytes() == page


def test_a_front_design_without_time_histories_is_said_so_on_the_page(pareto_run, tmp_path):
    """A design whose end-of-run simulation failed is recorded as null: the page still
    builds, and selecting it names the failure instead of drawing stale traces."""
    import re
    copy = tmp_path / pareto_run.name
    shutil.copytree(pareto_run, copy)
    data = json.loads((copy / "front_signals.json").read_text())
    data["front"][1] = None
    (copy / "front_signals.json").write_text(json.dumps(data))
    assert main(["report", str(copy)]) == 0
    page = (copy / "report.html").read_text()
    [blob] = re.findall(r'<script type="application/json" id="fig-pareto-histories-data">'
                        r"(.*?)</script>", page)
    front = json.loads(blob)["front"]
    assert len(front) == len(data["front"]) and front[1] is None and front[0] is not None
    assert "its simulation failed" in page


def test_report_md_shows_every_plot_and_flags_optima_on_the_box(paper_run):
    """Every PNG of the folder is embedded, and a design of note with a variable on a bound
    of the design box says so (the box, not the physics, stopped it there)."""
    from optimizer import config
    text = (paper_run / "report.md").read_text()
    for png in sorted(p.name for p in paper_run.glob("*.png")):
        assert f"]({png})" in text, png
    data = json.loads((paper_run / "result.json").read_text())
    box = {d.name: (d.lower, d.upper) for d in config.paper().design}
    on = [(n, "lower" if v == box[n][0] else "upper") for n, v in data["best"]["design"].items()
          if v in box[n]]
    for name, side in on:
        assert f"`{name}` on its {side} bound" in text
    assert bool(on) == ("The design box, not the physics" in text)


def test_the_envelope_keeps_each_bucket_s_finite_minimum_and_maximum_in_time_order():
    """The page's thinned traces against the rule written here, bucket by bucket."""
    import math

    import numpy as np

    from optimizer.histories import envelope
    rng = np.random.default_rng(5)
    for n, points in ((9001, 2000), (4000, 10), (2001, 2000), (777, 3)):
        y = rng.normal(size=n)
        y[rng.integers(0, n, n // 10)] = np.nan
        y[rng.integers(0, n, n // 50)] = np.inf
        y[: math.ceil(n / max(1, points // 2))] = np.nan  # a bucket with no finite value
        t = np.arange(n) * 1e-3
        size = math.ceil(n / max(1, points // 2))
        want = []
        for start in range(0, n, size):
            seg = y[start:start + size]
            ok = np.flatnonzero(np.isfinite(seg))
            if not len(ok):
                want.append(start)
                continue
            lo = start + ok[np.argmin(seg[ok])]
            hi = start + ok[np.argmax(seg[ok])]
            want += sorted({int(lo), int(hi)})
        te, ye = envelope(t, y, points)
        assert np.array_equal(te, t[want]) and np.array_equal(ye, y[want], equal_nan=True)
    t = np.arange(50.0)
    assert envelope(t, t, 2000)[0] is t  # short traces as they are
