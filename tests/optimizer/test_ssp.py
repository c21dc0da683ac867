"""SSP export and import (optimizer/ssp.py): every file a run writes is valid against the SSP
1.0 schemas fmpy ships, fmpy's own SSP reader and simulator run the packages and reproduce
the run's measures, a parameter set read back gives the design bit for bit, and bad
parameter sets are refused with one line naming the file and the element.

``python tests/optimizer/test_ssp.py RUN_DIR [--omsimulator BINARY]`` prints, per scenario,
best.ssp simulated by fmpy (and OMSimulator) against the run's result.json.
"""
from __future__ import annotations

import json
import math
import os
import shutil
import sys
import textwrap
import zipfile
from pathlib import Path

import pytest

from optimizer import config, run_campaign, ssp

SCHEMAS = Path(__import__("fmpy").__file__).parent / "ssp" / "schema"
SSD_NS = {"ssd": ssp.SSD, "oms": ssp.OMS}


def schema(name: str):
    from lxml import etree
    return etree.XMLSchema(file=str(SCHEMAS / name))


def assert_valid(data: bytes, xsd: str, what: str) -> None:
    from lxml import etree
    s = schema(xsd)
    assert s.validate(etree.fromstring(data)), f"{what}: {s.error_log}"


def assert_package_valid(path: Path) -> None:
    """Every SSD and SSV in the archive valid, and fmpy reads it validating."""
    from fmpy.ssp.ssd import read_ssd
    with zipfile.ZipFile(path) as z:
        names = z.namelist()
        assert names[0] == "SystemStructure.ssd"
        for n in names:
            if n.endswith(".ssd"):
                assert_valid(z.read(n), "SystemStructureDescription.xsd", f"{path}:{n}")
            elif n.endswith(".ssv"):
                assert_valid(z.read(n), "SystemStructureParameterValues.xsd", f"{path}:{n}")
    read_ssd(str(path), validate=True)


def assert_run_valid(run_dir: Path) -> list[Path]:
    files = sorted(run_dir.glob("*.ssv")) + sorted(run_dir.glob("*.ssp"))
    for f in files:
        if f.suffix == ".ssv":
            assert_valid(f.read_bytes(), "SystemStructureParameterValues.xsd", str(f))
        else:
            assert_package_valid(f)
    return files


def opened(path: Path, scenario: str, workdir: Path | None) -> Path:
    """The package as a tool opens scenario ``scenario``'s variant: fmpy and OMSimulator's
    command line open SystemStructure.ssd only, so a copy with the variant in its place
    (``""``: the package itself)."""
    if not scenario:
        return path
    copy = Path(workdir) / f"{scenario}.ssp"
    with zipfile.ZipFile(path) as src, zipfile.ZipFile(copy, "w") as dst:
        for n in src.namelist():
            if n != "SystemStructure.ssd":
                dst.writestr(n, src.read(n))
        dst.writestr("SystemStructure.ssd", src.read(ssp.variant(scenario)))
    return copy


def experiment(path: Path) -> tuple[float, float]:
    """The default SSD's stop time and communication step."""
    from lxml import etree
    root = etree.fromstring(zipfile.ZipFile(path).read("SystemStructure.ssd"))
    return (float(root.find("ssd:DefaultExperiment", SSD_NS).get("stopTime")),
            float(root.find(".//oms:FixedStepMaster", SSD_NS).get("stepSize")))


def simulate_package(path: Path, scenario: str = "", workdir: Path | None = None) -> dict:
    """Simulate the package with fmpy (``fmpy.ssp.simulation.simulate_ssp``) as a tool that
    opens scenario ``scenario``'s variant (``""``: the default SSD): its stop time and step,
    the parameter sets its component binds, in order. Returns each connector's value at the
    end, by name."""
    from fmpy.ssp.simulation import simulate_ssp
    from fmpy.ssp.ssd import Parameter, ParameterSet, read_ssd
    path = opened(path, scenario, workdir)
    stop, step = experiment(path)
    description = read_ssd(str(path), validate=True)
    [component] = description.system.elements
    # simulate_ssp applies one parameter set, names prefixed with the component's
    merged = ParameterSet(name="bound")
    for binding in component.parameterBindings:
        for values in binding.parameterValues:
            for p in values.parameters:
                merged.parameters.append(Parameter(name=f"{component.name}.{p.name}",
                                                   type=p.type, value=p.value))
    rows = simulate_ssp(str(path), stop_time=stop, step_size=step, parameter_set=merged)
    return {n.split(".", 1)[1]: float(rows[n][-1]) for n in rows.dtype.names[1:]}


def rel(a: float, b: float) -> float:
    return abs(a - b) / max(abs(b), 1e-300)


def paper_config(fmu_path: Path, out: Path, **extra) -> config.CampaignConfig:
    cfg = config.paper().with_overrides(fmu=str(fmu_path), out=str(out), swarm_size=4,
                                        iterations=2, workers=1)
    return cfg


# -- export --------------------------------------------------------------------------------

def test_a_paper_run_writes_valid_parameter_sets_and_a_package_fmpy_reproduces(fmu_path,
                                                                                tmp_path):
    result = run_campaign(paper_config(fmu_path, tmp_path), progress=False)
    run = result.run_dir
    files = [f.name for f in assert_run_valid(run)]
    assert files == ["baseline.ssv", "best.ssv", "reference-table2.ssv", "best.ssp"]
    with zipfile.ZipFile(run / "best.ssp") as z:
        assert sorted(z.namelist()) == ["SystemStructure.ssd", f"resources/{fmu_path.name}",
                                        "resources/best.ssv", "resources/fixed.ssv"]
        assert z.read(f"resources/{fmu_path.name}") == fmu_path.read_bytes()
        assert z.read("resources/best.ssv") == (run / "best.ssv").read_bytes()
    got = simulate_package(run / "best.ssp")
    recorded = json.loads((run / "result.json").read_text())["best"]["metrics"]
    measures = {m.name: m.running_output for m in paper_config(fmu_path, tmp_path).measures}
    assert set(measures) == set(recorded)
    for name, output in measures.items():
        assert rel(got[output], recorded[name]) <= 1e-9, (name, got[output], recorded[name])


def test_the_units_are_the_modelDescription_s(fmu_path):
    model = ssp.Model.read(fmu_path)
    data = ssp.parameter_set("p", {"k_sf": 1.0, "k_pn": 2.0, "c_p": 3.0, "road": 2,
                                   "road_seed": 1, "dt": 1e-3}, model)
    assert_valid(data, "SystemStructureParameterValues.xsd", "p")
    text = data.decode()
    for line in ('<ssv:Real value="1.0" unit="N/m" />', '<ssv:Real value="2.0" unit="N/m3" />',
                 '<ssv:Real value="3.0" unit="N.s/m" />', '<ssv:Real value="0.001" unit="s" />',
                 '<ssv:Integer value="2" />', '<ssv:Integer value="1" />',
                 '<ssc:Unit name="N/m3">', '<ssc:BaseUnit kg="1" m="-2" s="-2" />',
                 '<ssc:BaseUnit kg="1" s="-1" />'):
        assert line in text, line


@pytest.mark.slow
def test_a_robust_run_s_package_reproduces_every_scenario_in_fmpy(fmu_path, tmp_path):
    cfg = config.named("robust").with_overrides(fmu=str(fmu_path), out=str(tmp_path),
                                                swarm_size=2, iterations=1, workers=1)
    result = run_campaign(cfg, progress=False)
    run = result.run_dir
    assert_run_valid(run)
    with zipfile.ZipFile(run / "best.ssp") as z:
        names = set(z.namelist())
    for sc in cfg.scenarios:
        assert {ssp.variant(sc.name), f"resources/fixed-{sc.name}.ssv"} <= names
    recorded = json.loads((run / "result.json").read_text())["best"]["metrics"]
    for sc in cfg.scenarios:
        got = simulate_package(run / "best.ssp", sc.name, tmp_path)
        for m in cfg.measures:
            want = recorded[f"{sc.name}.{m.name}"]
            assert rel(got[m.running_output], want) <= 1e-9, (sc.name, m.name)


@pytest.mark.slow
def test_a_pareto_run_hands_over_its_knee_and_a_sensitivity_run_no_optimum(fmu_path, tmp_path):
    pareto = config.named("pareto").with_overrides(fmu=str(fmu_path), out=str(tmp_path),
                                                   swarm_size=8, iterations=2, workers=1)
    result = run_campaign(pareto, progress=False)
    files = [f.name for f in assert_run_valid(result.run_dir)]
    assert files == ["baseline.ssv", "knee.ssv", "reference-table2.ssv", "knee.ssp"]
    knee = result.study.front[result.study.knee]
    got = simulate_package(result.run_dir / "knee.ssp")
    recorded = json.loads((result.run_dir / "result.json").read_text())
    metrics = recorded["front"][recorded["knee"]]["metrics"]
    assert knee.design == recorded["front"][recorded["knee"]]["design"]
    for m in pareto.measures:
        assert rel(got[m.running_output], metrics[m.name]) <= 1e-9, m.name
    sobol = config.named("sensitivity").with_overrides(fmu=str(fmu_path), out=str(tmp_path),
                                                       swarm_size=8, workers=1)
    result = run_campaign(sobol, progress=False)
    assert [f.name for f in assert_run_valid(result.run_dir)] == ["baseline.ssv",
                                                                   "reference-table2.ssv"]


@pytest.mark.slow
def test_a_calibration_hands_over_its_estimate(fmu_path, tmp_path):
    cfg = config.named("calibrate").with_overrides(fmu=str(fmu_path), out=str(tmp_path),
                                                   swarm_size=1, iterations=8, workers=1)
    result = run_campaign(cfg, progress=False)
    files = [f.name for f in assert_run_valid(result.run_dir)]
    assert files == ["baseline.ssv", "estimate.ssv", "reference-truth.ssv", "estimate.ssp"]
    estimate = json.loads((result.run_dir / "result.json").read_text())["best"]["design"]
    read = ssp.read_design(result.run_dir / "estimate.ssv", ssp.Model.read(fmu_path),
                           cfg.design_names, "baseline.ssv")
    assert read == estimate  # exactly: the file holds each double's shortest repr


def test_a_foreign_fmu_s_run_writes_valid_files_fmpy_runs(test_fmus, tmp_path):
    cfg = config.from_dict({
        "name": "early",
        "fmu": {"path": str(test_fmus["early"]), "stop_time": 20.0, "parameters": {"k": 4.0}},
        "design": {"c": [0.3, 8.0]},
        "objective": {"terms": [{"output": "ise", "reduction": "final", "weight": 1.0,
                                 "running_output": "ise"}]},
        "baseline": {"c": 0.5},
        "pso": {"swarm_size": 4, "iterations": 2},
        "run": {"seed": 2, "workers": 1, "out": str(tmp_path)},
    })
    result = run_campaign(cfg, progress=False)
    files = [f.name for f in assert_run_valid(result.run_dir)]
    assert files == ["baseline.ssv", "best.ssv", "best.ssp"]
    assert '<ssv:Real value="4.0" unit="N/m" />' in zipfile.ZipFile(
        result.run_dir / "best.ssp").read("resources/fixed.ssv").decode()
    got = simulate_package(result.run_dir / "best.ssp")
    recorded = json.loads((result.run_dir / "result.json").read_text())["best"]["metrics"]
    assert rel(got["ise"], recorded[cfg.measures[0].name]) <= 1e-9


def test_every_fmi3_scalar_type_is_written_and_read_back(test_fmus, tmp_path):
    model = ssp.Model.read(test_fmus["typed"])
    values = {"a": 0.5, "n": 3, "on": True, "r": 2.0, "mode": 1, "tag": "text",
              "blob": "0aff", "i8": -3, "u8": 7, "i16": -300, "u16": 600, "i32": -7,
              "u32": 8, "i64": -9, "u64": 10, "u": 0.25, "hold": False}
    data = ssp.parameter_set("typed", values, model)
    assert_valid(data, "SystemStructureParameterValues.xsd", "typed")
    text = data.decode()
    for line in ('<ssv:Real value="0.5" unit="1/s" />', '<ssv:Boolean value="true" />',
                 '<ssv:String value="text" />', '<ssv:Binary value="0aff" />',
                 '<ssv:Integer value="-300" />'):
        assert line in text, line
    assert '<ssv:Enumeration' not in text  # as the Integer FMI sets, which SSP tools read
    path = tmp_path / "typed.ssv"
    path.write_bytes(data)
    assert {p.name: p.value for p in ssp.read_parameters(path, model)} == values


# -- import --------------------------------------------------------------------------------

def write_config(tmp_path: Path, fmu_path: Path, tables: str) -> Path:
    text = config.paper_text()
    start, end = text.index("[baseline]"), text.index("[report]")
    text = text[:start] + textwrap.dedent(tables) + "\n" + text[end:]
    text = text.replace('path = ""', f'path = "{fmu_path}"', 1)
    path = tmp_path / "study.toml"
    path.write_text(text)
    return path


def test_best_ssv_read_back_as_baseline_gives_the_optimum_s_F_bit_for_bit(fmu_path, tmp_path):
    first = run_campaign(paper_config(fmu_path, tmp_path / "a"), progress=False)
    shutil.copy(first.run_dir / "best.ssv", tmp_path / "best.ssv")
    shutil.copy(first.run_dir / "reference-table2.ssv", tmp_path / "table2.ssv")
    cfg = config.load(write_config(tmp_path, fmu_path, """
        [baseline]
        ssv = "best.ssv"

        [references.table2]
        ssv = "table2.ssv"
        """)).with_overrides(out=str(tmp_path / "b"), swarm_size=4, iterations=1, workers=1)
    assert cfg.baseline == first.best.design
    assert cfg.references["table2"] == config.paper().references["table2"]
    second = run_campaign(cfg, progress=False)
    assert second.baseline.objective == first.best.objective
    assert second.baseline.metrics == first.best.metrics
    assert second.references["table2"].objective == first.references["table2"].objective


def test_simulate_takes_an_ssv(fmu_path, tmp_path, capsys):
    from optimizer.__main__ import main
    model = ssp.Model.read(fmu_path)
    design = dict(config.paper().references["table2"])
    (tmp_path / "t2.ssv").write_bytes(ssp.parameter_set("t2", {**design, "dt": 0.001}, model))
    assert main(["simulate", "--fmu", str(fmu_path), "--ssv", str(tmp_path / "t2.ssv")]) == 0
    out = capsys.readouterr().out
    assert main(["simulate", "--fmu", str(fmu_path),
                 *[f"{n}={v!r}" for n, v in design.items()]]) == 0
    assert capsys.readouterr().out == out
    # a name=value after it wins over the file's
    assert main(["simulate", "--fmu", str(fmu_path), "--ssv", str(tmp_path / "t2.ssv"),
                 "c_p=500"]) == 0
    assert "c_p                              500  N.s/m" in capsys.readouterr().out


@pytest.mark.parametrize("command", [[], ["run", "robust"], ["resume", "somewhere"],
                                     ["config"], ["studies"]])
def test_ssv_is_refused_where_it_would_be_ignored(command, capsys):
    from optimizer.__main__ import main
    assert main([*command, "--ssv", "best.ssv"]) == 2
    name = command[0] if command else "paper"
    assert capsys.readouterr().err == (
        f'error: --ssv does not apply to {name} (only to simulate; a study reads a design as '
        f'[baseline] ssv = "FILE.ssv")\n')


UNITS = """
  <ssv:Units>
    <ssc:Unit name="kN/m"><ssc:BaseUnit kg="1" s="-2" factor="1000"/></ssc:Unit>
    <ssc:Unit name="odd"><ssc:BaseUnit kg="1" s="-2" factor="0.001" offset="5"/></ssc:Unit>
    <ssc:Unit name="m"><ssc:BaseUnit m="1"/></ssc:Unit>
  </ssv:Units>"""


def ssv(parameters: str, units: str = UNITS) -> str:
    return (f'<?xml version="1.0" encoding="UTF-8"?>\n<ssv:ParameterSet version="1.0" '
            f'name="t" xmlns:ssv="{ssp.SSV}" xmlns:ssc="{ssp.SSC}">\n<ssv:Parameters>'
            f'{parameters}</ssv:Parameters>{units}</ssv:ParameterSet>\n')


def real(name: str, value, unit: str | None = None) -> str:
    u = f' unit="{unit}"' if unit else ""
    return f'<ssv:Parameter name="{name}"><ssv:Real value="{value}"{u}/></ssv:Parameter>'


def test_units_with_factor_and_offset_are_converted(fmu_path, tmp_path):
    model = ssp.Model.read(fmu_path)
    path = tmp_path / "u.ssv"
    path.write_text(ssv(real("k_sf", 35, "kN/m") + real("k_sr", 30e6, "odd")
                        + real("k_p", 55000.0)))
    got = {p.name: p.value for p in ssp.read_parameters(path, model)}
    # kN/m: 35 * 1000 N/m; odd: 0.001 * x + 5 in SI (N/m, the FMU's unit)
    assert got == {"k_sf": 35000.0, "k_sr": 30005.0, "k_p": 55000.0}


def bad(tmp_path: Path, text: str, fmu_path: Path, names=None) -> str:
    path = tmp_path / "bad.ssv"
    path.write_text(text)
    model = ssp.Model.read(fmu_path)
    with pytest.raises(ssp.SspError) as e:
        if names is None:
            ssp.read_parameters(path, model)
        else:
            ssp.read_design(path, model, names, "[baseline]")
    message = str(e.value)
    assert "\n" not in message and message.startswith(f"{path}: ")
    return message


def test_bad_parameter_sets_are_refused_in_one_line(fmu_path, tmp_path):
    names = config.paper().design_names
    at = f"{tmp_path / 'bad.ssv'}: "
    assert bad(tmp_path, ssv(real("k_zz", 1.0)), fmu_path) == (
        at + '<Parameter name="k_zz">: the FMU has no variable \'k_zz\'')
    assert bad(tmp_path, ssv('<ssv:Parameter name="k_sf"><ssv:Integer value="3"/>'
                             '</ssv:Parameter>'), fmu_path) == (
        at + '<Parameter name="k_sf">: <Integer> given, the FMU\'s k_sf is Real (an SSP Real)')
    assert bad(tmp_path, ssv(real("k_sf", 1.0, "furlong")), fmu_path) == (
        at + '<Parameter name="k_sf">: unit="furlong" is not defined in the file\'s <Units>')
    assert bad(tmp_path, ssv(real("k_sf", 1.0, "m")), fmu_path) == (
        at + '<Parameter name="k_sf">: unit="m" cannot be converted to the FMU\'s \'N/m\' '
             '(other SI base units)')
    assert bad(tmp_path, ssv(real("k_sf", -1.0)), fmu_path) == (
        at + '<Parameter name="k_sf">: value = -1 is outside the FMU\'s range (0, inf)')
    assert bad(tmp_path, ssv(real("k_sf", "INF")), fmu_path).endswith(
        "value = inf must be a finite number (the FMU's range is (0, inf))")
    assert bad(tmp_path, ssv('<ssv:Parameter name="road"><ssv:Enumeration value="gravel"/>'
                             '</ssv:Parameter>'), fmu_path) == (
        at + '<Parameter name="road">: <Enumeration value=\'gravel\'> must be one of '
             'external, bump, iso8608, file')
    malformed = bad(tmp_path, ssv(real("k_sf", 1.0)).replace("</ssv:Parameters>", ""),
                    fmu_path)
    assert malformed.startswith(at + "not a valid SSP parameter set: ") and "line" in malformed
    invalid = bad(tmp_path, ssv(real("k_sf", "stiff")), fmu_path)
    assert invalid.startswith(at + "not a valid SSP parameter set: ") and "Real" in invalid
    # as a design: only design variables, and all of them
    everything = "".join(real(n, v) for n, v in config.paper().baseline.items())
    assert bad(tmp_path, ssv(everything + real("dt", 0.001)), fmu_path, names) == (
        at + '<Parameter name="dt"> is not a design variable of [baseline] (the design: '
             + ", ".join(names) + ")")
    assert bad(tmp_path, ssv(real("k_sf", 35000.0)), fmu_path, names) == (
        at + 'no <Parameter name="k_sr"> (every design variable needs a value; [baseline])')


def test_a_config_naming_a_missing_or_linked_ssv_is_refused(fmu_path, tmp_path):
    cfg = write_config(tmp_path, fmu_path, """
        [baseline]
        ssv = "nowhere.ssv"
        """)
    with pytest.raises(config.ConfigError, match=r"nowhere\.ssv: No such file"):
        config.load(cfg)
    (tmp_path / "real.ssv").write_text(ssv(real("k_sf", 1.0)))
    os.symlink(tmp_path / "real.ssv", tmp_path / "nowhere.ssv")
    with pytest.raises(config.ConfigError, match=r"nowhere\.ssv: Too many levels"):
        config.load(cfg)
    cfg.write_text(cfg.read_text().replace('ssv = "nowhere.ssv"', 'ssv = "real.ssv"\nk_sf = 1'))
    with pytest.raises(config.ConfigError, match=r"^baseline: ssv names the whole design; "
                                                 r"k_sf cannot stand beside it$"):
        config.load(cfg)


# -- the closing note's numbers ------------------------------------------------------------

def omsimulate(binary: str, path: Path, scenario: str, workdir: Path) -> dict:
    """Run the package in OMSimulator (``OMSimulator --resultFile=R.mat --stopTime=T``: its
    command line sets the stop time, default 1 s, over the SSD's) and read every variable's
    last value from the .mat result (full doubles; the .csv has 12 digits)."""
    import subprocess
    import numpy as np
    import scipy.io
    path = opened(path, scenario, workdir)
    stop, _ = experiment(path)  # the step: OMSimulator reads the SSD's FixedStepMaster
    result = workdir / f"{scenario or 'default'}_res.mat"
    subprocess.run([binary, f"--resultFile={result.name}", f"--stopTime={stop!r}",
                    str(path.resolve())], cwd=workdir, check=True, capture_output=True,
                   timeout=600)
    m = scipy.io.loadmat(result, chars_as_strings=False)
    chars = m["name"]
    names = ["".join(chars[:, j]).rstrip() for j in range(chars.shape[1])]
    out = {}
    for j, n in enumerate(names):  # Dymola's format: dataInfo = (matrix, +-column)
        matrix, column = int(m["dataInfo"][0][j]), int(m["dataInfo"][1][j])
        data = m[f"data_{matrix or 2}"]
        out[n.rsplit(".", 1)[-1]] = float(np.sign(column) * data[abs(column) - 1, -1])
    return out


def compare(run_dir: Path, omsimulator: str = "") -> None:
    """Per scenario: each measure of best.ssp simulated in fmpy (and in OMSimulator, given
    its binary) against result.json's, and F from those measures."""
    import tempfile
    run_dir = Path(run_dir)
    result = json.loads((run_dir / "result.json").read_text())
    cfg = config.from_dict(result["config"])
    best = result["best"]
    problem = cfg.problem()
    print(f"{run_dir.name}: F = {best['objective']!r} (result.json)")
    tools = {"fmpy": lambda sc, tmp: simulate_package(run_dir / "best.ssp", sc, tmp)}
    if omsimulator:
        tools["OMSimulator"] = lambda sc, tmp: omsimulate(omsimulator, run_dir / "best.ssp",
                                                          sc, tmp)
    for tool, run in tools.items():
        worst = 0.0
        metrics = {}
        with tempfile.TemporaryDirectory() as tmp:
            for sc in [s.name for s in cfg.scenarios] or [""]:
                got = run(sc, Path(tmp))
                for m in cfg.measures:
                    key = f"{sc}.{m.name}" if sc else m.name
                    want = best["metrics"][key]
                    value = got[m.running_output or m.output]
                    metrics[problem.metric_key(key)] = value
                    r = rel(value, want)
                    worst = max(worst, r)
                    print(f"  {tool:11s} {sc or '-':10s} {m.name:22s} {value!r:24} report "
                          f"{want!r:24} rel {r:.1e}")
        f = problem.rescore(best["design"], metrics, "ok", "").objective
        same = "bit for bit" if f == best["objective"] else f"rel {rel(f, best['objective']):.1e}"
        print(f"  {tool}: F from its measures {f!r}, report {best['objective']!r} ({same}); "
              f"largest relative difference of a measure {worst:.1e}")


if __name__ == "__main__":
    import argparse
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[-1])
    parser.add_argument("run_dirs", nargs="+")
    parser.add_argument("--omsimulator", default="", help="an OMSimulator binary: run it too")
    args = parser.parse_args()
    for folder in args.run_dirs:
        compare(Path(folder), args.omsimulator)
