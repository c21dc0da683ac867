"""The signal figures and the sweep map as a reader sees them: the wheel lift-off line on the
tire-force panel (its level computed here by hand from MODEL.md's masses and geometry), the
window of a long record, one spelling of units, the feasible cells of a sweep."""
from __future__ import annotations

import dataclasses
from pathlib import Path
from types import SimpleNamespace

import numpy as np
import pytest
from matplotlib.collections import LineCollection, QuadMesh
from matplotlib.contour import ContourSet
from matplotlib.patches import Rectangle

from optimizer import config, default_fmu, html_report, plots, report
from optimizer.units import display, display_label
from tests.optimizer.test_plots import figures, no_open_figures  # noqa: F401 (fixtures)

STUDIES = Path(config.__file__).parent / "studies"

# MODEL.md's Table 1 (SI units) and gravity, typed here rather than taken from the code.
G = 9.81
M_WF, M_WR, M_V, M_P = 60.0, 50.0, 700.0, 95.0
L_F, L_R, L_P = 1.2, 1.7, 0.4


def static_by_hand(m_p: float = M_P, g: float = G) -> tuple[float, float]:
    """MODEL.md (ride) 4: the seat sits L_p ahead of the centre of gravity."""
    L = L_F + L_R
    return (g * (M_WF + (M_V * L_R + m_p * (L_R + L_P)) / L),
            g * (M_WR + (M_V * L_F + m_p * (L_F - L_P)) / L))


@pytest.fixture
def signal_figures(monkeypatch):
    """The figures :func:`report.plot_signals` saves (``figures``: those of :mod:`plots`)."""
    seen = []
    save = report._save

    def spy(fig, path):
        seen.append(fig)
        save(fig, path)
    monkeypatch.setattr(report, "_save", spy)
    return seen


def robust():
    return config.load(STUDIES / "robust.toml")


# ---------------------------------------------------------------- the static load

def test_the_printed_table1_loads_are_the_hand_computation():
    # MODEL.md prints 5289 N and 3589 N for Table 1; the hand formula must give them.
    f, r = static_by_hand()
    assert round(f) == 5289 and round(r) == 3589


def test_lift_off_level_is_minus_the_static_load_of_the_scenario_and_design():
    cfg = robust()
    levels = default_fmu.lift_off_levels(cfg, "C20_light", {"a": {}, "b": {"m_p": 120.0}},
                                         ["a_p_w", "F_tire_f", "F_tire_r"])
    f75, r75 = static_by_hand(m_p=75.0)           # C20_light sets m_p = 75
    f120, r120 = static_by_hand(m_p=120.0)        # a design value wins over the scenario's
    assert levels["F_tire_f"]["a"] == pytest.approx(-f75, rel=1e-12)
    assert levels["F_tire_r"]["a"] == pytest.approx(-r75, rel=1e-12)
    assert levels["F_tire_f"]["b"] == pytest.approx(-f120, rel=1e-12)
    assert levels["F_tire_r"]["b"] == pytest.approx(-r120, rel=1e-12)
    assert set(levels) == {"F_tire_f", "F_tire_r"}
    heavy = default_fmu.lift_off_levels(cfg, "C20_heavy", {"a": {}}, ["F_tire_r"])
    assert set(heavy) == {"F_tire_r"}
    assert heavy["F_tire_r"]["a"] == pytest.approx(-static_by_hand(m_p=115.0)[1], rel=1e-12)


def test_lift_off_level_takes_the_fixed_parameters():
    cfg = robust()
    cfg = dataclasses.replace(cfg, fmu=dataclasses.replace(
        cfg.fmu, parameters={**cfg.fmu.parameters, "g": 9.0}))
    levels = default_fmu.lift_off_levels(cfg, "C20_light", {"a": {}}, ["F_tire_r"])
    assert levels["F_tire_r"]["a"] == pytest.approx(-static_by_hand(75.0, g=9.0)[1], rel=1e-12)


def test_another_fmus_static_load_is_not_guessed():
    cfg = robust()
    cfg = dataclasses.replace(cfg, fmu=dataclasses.replace(cfg.fmu, path="/x/Other.fmu"))
    assert default_fmu.lift_off_levels(cfg, "C20_light", {"a": {}}, ["F_tire_r"]) == {}


def test_the_tire_forces_are_the_model_cores_and_no_other_output_has_a_level():
    from fmu_src.model import TIRE_FORCE_NAMES
    assert default_fmu.TIRE_FORCES == TIRE_FORCE_NAMES
    assert default_fmu.lift_off_levels(robust(), "C20_light", {"a": {}}, ["a_p", "x_v"]) == {}


def series_of(t, **outputs):
    return {"time": np.asarray(t, float), **{k: np.asarray(v, float) for k, v in outputs.items()}}


def test_the_tire_panel_draws_the_level_labelled(tmp_path, signal_figures):
    t = np.linspace(0.0, 3.0, 301)
    series = {"before": series_of(t, a_p=np.sin(t), F_tire_r=900 * np.sin(5 * t)),
              "after": series_of(t, a_p=np.cos(t), F_tire_r=400 * np.sin(5 * t))}
    level = -static_by_hand()[1]
    report.plot_signals(series, [("a_p", "seat acc. (m/s2)"), ("F_tire_r", "rear force (N)")],
                        tmp_path / "f.png", "two designs",
                        {"F_tire_r": {"before": level, "after": level}})
    fig = signal_figures[0]
    seat, tire = fig.axes[:2]
    dashed = [ln for ln in tire.get_lines() if ln.get_linestyle() == "--"]
    assert len(dashed) == 1 and set(dashed[0].get_ydata()) == {level}
    assert tire.get_ylim()[0] < level                 # on the axes, not clipped away
    assert [a.get_text() for a in tire.texts] == [
        "wheel lift-off: dynamic force = -static load = -3589 N"]
    assert not [ln for ln in seat.get_lines() if ln.get_linestyle() == "--"]
    assert seat.get_ylabel() == "seat acc. (m/s²)"    # one spelling of units
    assert fig._suptitle.get_text() == "two designs"  # 3 s: the whole record, no window
    assert tire.get_xlim()[1] >= 3.0


def test_designs_with_different_loads_get_one_line_each(tmp_path, signal_figures):
    t = np.linspace(0.0, 1.0, 11)
    series = {"light": series_of(t, F_tire_f=t), "heavy": series_of(t, F_tire_f=-t)}
    report.plot_signals(series, [("F_tire_f", "F (N)")], tmp_path / "f.png", "",
                        {"F_tire_f": {"light": -5000.0, "heavy": -5500.0}})
    texts = sorted(a.get_text() for a in signal_figures[0].axes[0].texts)
    assert texts == ["lift-off of heavy: -5500 N", "lift-off of light: -5000 N"]


# ---------------------------------------------------------------- long records

def spike_at(t0: float, end: float = 60.0, dt: float = 0.01):
    t = np.arange(0.0, end + dt / 2, dt)
    return t, np.where(np.abs(t - t0) < dt / 2, 50.0, np.sin(t))


@pytest.mark.parametrize("at, expected", [(47.0, (42.0, 52.0)), (58.5, (50.0, 60.0)),
                                          (1.0, (0.0, 10.0))])
def test_a_long_record_is_windowed_around_its_largest_excursion(at, expected):
    t, y = spike_at(at)
    start, end = report.window({"d": series_of(t, a_p=y)}, "a_p")
    assert (start, end) == pytest.approx(expected, abs=1e-9)


def test_the_largest_excursion_is_over_every_design():
    t, y = spike_at(20.0)
    quiet = series_of(t, a_p=np.sin(t))
    assert report.window({"q": quiet, "s": series_of(t, a_p=y)}, "a_p") == \
        pytest.approx((15.0, 25.0), abs=1e-9)


def test_a_record_of_ten_seconds_is_shown_whole():
    t, y = spike_at(3.0, end=10.0)
    assert report.window({"d": series_of(t, a_p=y)}, "a_p") is None


def test_the_windowed_figure_shows_and_names_its_window(tmp_path, signal_figures):
    t, y = spike_at(47.0)
    report.plot_signals({"d": series_of(t, a_p=y)}, [("a_p", "seat acc. (m/s2)")],
                        tmp_path / "f.png", "long")
    fig = signal_figures[0]
    assert fig.axes[0].get_xlim() == pytest.approx((42.0, 52.0), abs=1e-9)
    line = fig.axes[0].get_lines()[0]
    assert line.get_xdata().min() >= 42.0 - 1e-9 and line.get_xdata().max() <= 52.0 + 1e-9
    assert fig._suptitle.get_text() == ("long\n10 s of 60 s: t = 42 to 52 s, around the "
                                        "largest excursion of seat acc. (m/s²)")


def test_report_md_says_a_long_record_is_windowed():
    cfg = robust()
    long = dataclasses.replace(cfg, fmu=dataclasses.replace(cfg.fmu, stop_time=60.0))
    text = "\n".join(report._figures(long))
    assert "longer than 10 s: the figure shows the 10 s around the largest excursion of " \
           "`a_p_w`" in text
    assert "Dashed on `F_tire_r`: where the wheel lifts off" in text
    assert "longer than" not in "\n".join(report._figures(cfg))      # 10 s: shown whole


# ---------------------------------------------------------------- dense traces

def test_dense_traces_are_layered_first_design_underneath(tmp_path, signal_figures):
    t = np.linspace(0.0, 10.0, 10001)
    series = {n: series_of(t, a_p=np.sin(t + k)) for k, n in enumerate(("base", "a", "b"))}
    report.plot_signals(series, [("a_p", "a")], tmp_path / "f.png", "")
    lines = signal_figures[0].axes[0].get_lines()
    assert [ln.get_label() for ln in lines] == ["base", "a", "b"]
    assert lines[0].get_linewidth() > lines[1].get_linewidth()
    assert lines[0].get_alpha() < lines[1].get_alpha()
    assert lines[0].get_zorder() < lines[1].get_zorder() < lines[2].get_zorder()
    assert len({ln.get_color() for ln in lines}) == 3


# ---------------------------------------------------------------- units

@pytest.mark.parametrize("unit, shown", [
    ("m/s2", "m/s²"), ("m/s^2", "m/s²"), ("rad/s2", "rad/s²"), ("N.s/m", "N·s/m"),
    ("N/m3", "N/m³"), ("kg.m2", "kg·m²"), ("m/s1.75", "m/s^1.75"), ("m", "m"), ("N", "N")])
def test_units_are_spelled_one_way(unit, shown):
    assert display(unit) == shown


@pytest.mark.parametrize("label, shown", [
    ("Wk-weighted seat acc. (m/s2)", "Wk-weighted seat acc. (m/s²)"),
    ("seat acc. (m/s²)", "seat acc. (m/s²)"), ("c_p (N.s/m)", "c_p (N·s/m)"),
    ("pitch (rad)", "pitch (rad)"), ("DLC_r_final", "DLC_r_final"),
    ("run (2.0)", "run (2.0)")])
def test_labels_show_their_unit_one_way(label, shown):
    assert display_label(label) == shown


def test_pareto_and_sweep_labels_use_the_same_spelling(tmp_path, figures):
    plots.plot_pareto([[1.0, 2.0], [2.0, 1.0]], ["a_p_w_rms (m/s2)", "x (N.s/m)"],
                      tmp_path / "p.png")
    ax = figures[0].axes[0]
    assert (ax.get_xlabel(), ax.get_ylabel()) == ("a_p_w_rms (m/s²)", "x (N·s/m)")
    x = np.array([[u, w] for w in (0.0, 1.0) for u in (1.0, 2.0)])
    plots.plot_sweep(x, ["k (N/m)", "c (N.s/m)"], {"a (m/s2)": x[:, 0]}, tmp_path / "s.png")
    ax = figures[1].axes[0]
    assert (ax.get_title(), ax.get_ylabel()) == ("a (m/s²)", "c (N·s/m)")


# ---------------------------------------------------------------- the sweep's feasible cells

def grid(values: np.ndarray, u=(1.0, 2.0, 4.0), w=(10.0, 20.0, 30.0)):
    """Points (u_i, w_j) with ``values[j, i]``."""
    x = np.array([[a, b] for b in w for a in u])
    return x, np.asarray(values, float).ravel()


def hatched(ax) -> list[tuple[float, float, float, float]]:
    return sorted(tuple(round(float(q), 9) for q in (p.get_x(), p.get_y(), p.get_width(),
                                                     p.get_height()))
                  for p in ax.patches if isinstance(p, Rectangle) and p.get_hatch() == "//")


def test_violated_cells_are_hatched_and_outlined_on_the_cell_edges(tmp_path, figures):
    # Only the corner (u = 4, w = 30) breaks v <= 5; a contour of this coarse field would
    # cut across cells, the outline follows the cell's own edges (3 to 5, 25 to 35).
    x, v = grid([[1, 2, 3], [2, 3, 4], [3, 4, 9]])
    plots.plot_sweep(x, ["u", "w"], {"v": v}, tmp_path / "s.png", limits={"v": 5.0})
    ax = figures[0].axes[0]
    assert hatched(ax) == [(3.0, 25.0, 2.0, 10.0)]
    outline = [c for c in ax.collections if isinstance(c, LineCollection)
               and not isinstance(c, ContourSet)]
    segments = sorted(tuple(map(tuple, np.round(s, 9))) for s in outline[0].get_segments())
    assert segments == [((3.0, 25.0), (3.0, 35.0)), ((3.0, 25.0), (5.0, 25.0))]
    assert not [c for c in ax.collections if isinstance(c, ContourSet)]
    assert any(isinstance(c, QuadMesh) for c in ax.collections)


def test_a_violated_cell_inside_is_outlined_on_its_four_edges(tmp_path, figures):
    x, v = grid([[1, 1, 1], [1, 9, 1], [1, 1, 1]])
    plots.plot_sweep(x, ["u", "w"], {"v": v}, tmp_path / "s.png", limits={"v": 5.0})
    ax = figures[0].axes[0]
    assert hatched(ax) == [(1.5, 15.0, 1.5, 10.0)]
    outline = [c for c in ax.collections if isinstance(c, LineCollection)
               and not isinstance(c, ContourSet)]
    segments = sorted(tuple(map(tuple, np.round(s, 9))) for s in outline[0].get_segments())
    assert segments == [((1.5, 15.0), (1.5, 25.0)), ((1.5, 15.0), (3.0, 15.0)),
                        ((1.5, 25.0), (3.0, 25.0)), ((3.0, 15.0), (3.0, 25.0))]


def test_a_limit_that_holds_nowhere_leaves_a_note_and_every_cell_hatched(tmp_path,
                                                                         figures):
    x, v = grid(np.full((3, 3), 10.0))
    plots.plot_sweep(x, ["u", "w"], {"v": v, "m": v}, tmp_path / "s.png",
                     limits={"v": 5.0, "m": 20.0}, senses={"m": "min"})
    v_ax, m_ax = figures[0].axes[:2]
    assert (v_ax.get_title(), m_ax.get_title()) == ("v", "m")
    assert [t.get_text() for t in v_ax.texts] == ["limit 5 holds at no point"]
    assert [t.get_text() for t in m_ax.texts] == ["limit 20 holds at no point"]
    assert len(hatched(v_ax)) == len(hatched(m_ax)) == 9


def test_a_sense_min_limit_hatches_the_low_side(tmp_path, figures):
    x, v = grid([[1, 2, 3], [2, 3, 4], [3, 4, 9]])
    plots.plot_sweep(x, ["u", "w"], {"v": v}, tmp_path / "s.png", limits={"v": 2.5},
                     senses={"v": "min"})
    ax = figures[0].axes[0]
    assert hatched(ax) == [(0.5, 5.0, 1.0, 10.0), (0.5, 15.0, 1.0, 10.0), (1.5, 5.0, 1.5, 10.0)]


def test_scattered_and_one_variable_sweeps_note_a_limit_that_holds_nowhere(tmp_path,
                                                                            figures):
    x = np.array([[1.0, 1.0], [2.0, 3.0], [5.0, 2.0]])
    plots.plot_sweep(x, ["u", "w"], {"v": [7.0, 8.0, 9.0]}, tmp_path / "s.png",
                     limits={"v": 5.0})
    ax = figures[0].axes[0]
    assert [t.get_text() for t in ax.texts] == ["limit 5 holds at no point"]
    plots.plot_sweep([1.0, 2.0, 3.0], ["u"], {"v": [7.0, 8.0, 9.0]}, tmp_path / "t.png",
                     limits={"v": 5.0})
    ax = figures[1].axes[0]
    assert [t.get_text() for t in ax.texts] == ["limit 5 holds at no point"]


# ---------------------------------------------------------------- the page's panels

def test_the_page_draws_the_lift_off_line_and_spells_units_one_way(monkeypatch):
    cfg = robust()
    drawn = []
    monkeypatch.setattr(html_report.Page, "figure", lambda self, name, fig, height=None:
                        drawn.append(fig))
    t = np.linspace(0.0, 1.0, 11)
    labels = ("un-optimized", "robust optimum (this run)")
    series = {"C20_light": {n: series_of(t, a_p_w=t, F_tire_r=t) for n in labels}}
    result = SimpleNamespace(compared=lambda report, suffix: [
        (n, SimpleNamespace(design={})) for n in labels])
    html_report.histories_section(html_report.Page("p"), result, cfg, series)
    fig = drawn[0]
    lines = [s for s in fig.layout.shapes if s.type == "line"]
    level = -static_by_hand(m_p=75.0)[1]
    assert [(s.y0, s.y1) for s in lines] == [pytest.approx((level, level))]
    assert lines[0].yref == "y2"                      # on the tire-force panel
    assert [a.text for a in fig.layout.annotations] == [
        f"wheel lift-off: dynamic force = -static load = {level:.0f} N"]
    assert fig.layout.yaxis.title.text == "Wk-weighted seat acc. (m/s²)"
    assert "(m/s²) = " in fig.data[0].hovertemplate
