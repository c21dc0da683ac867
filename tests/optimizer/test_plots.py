"""optimizer.plots: every study plot writes a whole PNG, survives empty and non-finite
inputs, rejects malformed arguments by name, and leaves no matplotlib figure open."""
from __future__ import annotations

import struct

import matplotlib
import matplotlib.pyplot as plt
import numpy as np
import pytest
from matplotlib.collections import PathCollection, QuadMesh

from optimizer import plots
from optimizer.sensitivity import Indices

PNG_SIGNATURE = b"\x89PNG\r\n\x1a\n"
NAN3 = np.full(3, np.nan)


@pytest.fixture
def figures(monkeypatch):
    """The figures handed to ``_save``, to check what was drawn, not only that bytes exist."""
    seen = []
    save = plots._save

    def spy(fig, path, title):
        seen.append(fig)
        save(fig, path, title)

    monkeypatch.setattr(plots, "_save", spy)
    return seen


@pytest.fixture(autouse=True)
def no_open_figures():
    """Every test, passing or raising, must leave pyplot's figure list as it found it."""
    plt.close("all")
    yield
    assert plt.get_fignums() == []


def assert_png(path, min_bytes=5000):
    """A complete, non-blank PNG, and no temporary file of the atomic write left behind."""
    data = path.read_bytes()
    assert data[:8] == PNG_SIGNATURE
    assert len(data) > min_bytes
    assert data[12:16] == b"IHDR"
    width, height = struct.unpack(">II", data[16:24])
    assert width > 100 and height > 100
    assert data.rstrip()[-8:-4] == b"IEND"          # not truncated
    image = matplotlib.image.imread(path)
    assert image.std() > 0                            # something besides background
    assert [p.name for p in path.parent.iterdir()] == [path.name]


def texts(fig) -> list[str]:
    """All text drawn in the figure's axes (notes, titles, legend entries)."""
    out = []
    for ax in fig.axes:
        out += [t.get_text() for t in ax.texts]
        legend = ax.get_legend()
        if legend is not None:
            out += [t.get_text() for t in legend.get_texts()]
    return out


def front(n, k, seed=0):
    """A genuine non-dominated set: points on the unit sphere's positive orthant."""
    p = np.abs(np.random.default_rng(seed).normal(size=(n, k)))
    return p / np.linalg.norm(p, axis=1, keepdims=True)


# ---------------------------------------------------------------- plot_pareto

def test_pareto_two_objectives_with_marks_and_knee(tmp_path, figures):
    path = tmp_path / "pareto.png"
    plots.plot_pareto(front(30, 2).tolist(), ["J1", "J2"], path,
                      marks={"paper Table 2": [0.8, 0.9]}, knee=4, title="front")
    assert_png(path)
    (fig,) = figures
    assert len([ax for ax in fig.axes if ax.get_visible()]) == 1
    labels = texts(fig)
    assert "knee" in labels and "paper Table 2" in labels


def test_pareto_three_objectives_has_the_three_pairs(tmp_path, figures):
    path = tmp_path / "pareto3.png"
    plots.plot_pareto(front(40, 3), ["a", "b", "c"], path, knee=0)
    assert_png(path)
    panels = [ax for ax in figures[0].axes if ax.get_label() != "<colorbar>"]
    pairs = [(ax.get_xlabel(), ax.get_ylabel()) for ax in panels]
    assert pairs == [("a", "b"), ("a", "c"), ("b", "c")]
    # each panel coloured by the objective it does not plot, its colour bar named so
    bars = [ax.get_ylabel() for ax in figures[0].axes if ax.get_label() == "<colorbar>"]
    assert bars == ["c", "b", "a"]
    F = front(40, 3)
    for ax, third in zip(panels, (2, 1, 0)):
        [points] = [c for c in ax.collections if len(c.get_offsets()) == len(F)]
        assert np.array_equal(points.get_array(), F[:, third])


@pytest.mark.parametrize("empty", [[], np.zeros((0, 2))])
def test_pareto_empty_front_says_no_feasible_design(tmp_path, figures, empty):
    path = tmp_path / "empty.png"
    plots.plot_pareto(empty, ["J1", "J2"], path, marks={"un-optimized": [1.0, 2.0]})
    assert_png(path, min_bytes=2000)
    assert "no feasible design" in texts(figures[0])


def test_pareto_non_finite_mark_is_listed_not_drawn(tmp_path, figures):
    path = tmp_path / "nan.png"
    plots.plot_pareto(front(10, 3), ["a", "b", "c"], path,
                      marks={"failed": [np.nan, 1.0, np.inf], "ok": [0.5, 0.5, 0.5]})
    assert_png(path)
    ax = figures[0].axes[0]
    assert "failed (not finite, not shown)" in texts(figures[0])
    # front + "ok": two scatter collections; the failed mark adds none
    assert len([c for c in ax.collections if isinstance(c, PathCollection)]) == 2


@pytest.mark.parametrize("F, labels, match", [
    (np.zeros((3, 4)), list("abcd"), "F must have k = 2 or 3"),
    (np.zeros((3, 1)), ["a"], "F must have k = 2 or 3"),
    ([], ["a"], "F must have k = 2 or 3"),
    (np.zeros((2, 2, 2)), ["a", "b"], "F must be a 2-D array"),
    (np.zeros((3, 2)), ["a", "b", "c"], "labels has 3 entries"),
])
def test_pareto_bad_shapes_raise(tmp_path, F, labels, match):
    with pytest.raises(ValueError, match=match):
        plots.plot_pareto(F, labels, tmp_path / "x.png")
    assert not (tmp_path / "x.png").exists()


def test_pareto_bad_mark_and_knee_raise(tmp_path):
    with pytest.raises(ValueError, match=r"marks\['paper'\] has 3 values"):
        plots.plot_pareto(front(5, 2), ["a", "b"], tmp_path / "x.png", marks={"paper": [1, 2, 3]})
    with pytest.raises(ValueError, match="knee = 5"):
        plots.plot_pareto(front(5, 2), ["a", "b"], tmp_path / "x.png", knee=5)
    with pytest.raises(ValueError, match="knee = -1"):
        plots.plot_pareto(front(5, 2), ["a", "b"], tmp_path / "x.png", knee=-1)


# ---------------------------------------------------------------- plot_hypervolume

def test_hypervolume(tmp_path, figures):
    path = tmp_path / "hv.png"
    plots.plot_hypervolume(range(1, 11), [1 - 0.5 ** g for g in range(10)], path, title="HV")
    assert_png(path)
    (line,) = figures[0].axes[0].get_lines()
    assert list(line.get_xdata()) == list(range(1, 11))


def test_hypervolume_lengths_must_match(tmp_path):
    with pytest.raises(ValueError, match="hypervolume has 2 values, generations has 3"):
        plots.plot_hypervolume([1, 2, 3], [0.1, 0.2], tmp_path / "hv.png")


# ---------------------------------------------------------------- plot_sobol

def indices(st, s1, failures=0):
    st, s1 = np.asarray(st, float), np.asarray(s1, float)
    return Indices(s1, 0.1 * np.abs(s1), st, 0.1 * st, failures)


def test_sobol_panels_in_order_with_an_undefined_measure(tmp_path, figures):
    path = tmp_path / "sobol.png"
    measures = {f"m{i}": indices([0.6, 0.3, 0.05], [0.5, 0.2, 0.01]) for i in range(4)}
    measures["broken"] = Indices(NAN3, NAN3, NAN3, NAN3, failures=7)
    plots.plot_sobol(["k_s", "c_s", "m_seat"], measures, path, title="Sobol")
    assert_png(path)
    shown = [ax for ax in figures[0].axes if ax.get_visible()]
    assert [ax.get_title() for ax in shown] == list(measures)
    assert len(shown[0].patches) == 6                 # S1 and ST bars for 3 variables
    assert "undefined: 7 failed evaluations" in [t.get_text() for t in shown[-1].texts]
    assert len(shown[-1].patches) == 0


def test_sobol_nan_conf_draws(tmp_path):
    ix = indices([0.6, 0.3], [0.5, 0.2])
    ix.S1_conf = np.array([np.nan, 0.01])
    plots.plot_sobol(["a", "b"], {"only": ix}, tmp_path / "s.png")
    assert_png(tmp_path / "s.png")


def test_sobol_length_mismatch_raises(tmp_path):
    with pytest.raises(ValueError, match=r"indices\['m'\]\.S1 has 2 values, variables has 3"):
        plots.plot_sobol(["a", "b", "c"], {"m": indices([0.1, 0.2], [0.1, 0.2])},
                         tmp_path / "s.png")


# ---------------------------------------------------------------- ranking

def test_ranking_orders_by_total_index():
    ix = indices([0.1, 0.7, 0.3], [0.05, 0.6, 0.2])
    assert ranking_names(["a", "b", "c"], ix) == ["b", "c", "a"]
    assert plots.ranking(["a", "b", "c"], ix)[0] == ("b", 0.7, 0.6)


def test_ranking_ties_by_s1_then_name():
    ix = indices([0.4, 0.4, 0.4, 0.9], [0.1, 0.3, 0.1, 0.0])
    assert ranking_names(["z", "y", "a", "w"], ix) == ["w", "y", "a", "z"]


def test_ranking_of_undefined_indices_is_empty():
    assert plots.ranking(["a", "b", "c"], Indices(NAN3, NAN3, NAN3, NAN3, failures=3)) == []
    # finite numbers but failures counted: still undefined
    assert plots.ranking(["a", "b"], indices([0.5, 0.2], [0.4, 0.1], failures=1)) == []
    assert plots.ranking(["a", "b"], indices([0.5, np.nan], [0.4, 0.1])) == []


def test_ranking_length_mismatch_raises():
    with pytest.raises(ValueError, match="variables has 3"):
        plots.ranking(["a", "b", "c"], indices([0.5, 0.2], [0.4, 0.1]))


def ranking_names(variables, ix):
    return [name for name, _, _ in plots.ranking(variables, ix)]


# ---------------------------------------------------------------- plot_sweep

def test_sweep_1d_sorted_and_non_finite_dropped(tmp_path, figures):
    path = tmp_path / "sweep1.png"
    x = [0.3, 0.1, 0.2, 0.0, 0.4]
    y = {"rms": [3.0, 1.0, np.nan, 0.0, 4.0], "peak": [1, 2, 3, 4, 5]}
    plots.plot_sweep(x, ["k_s"], y, path)
    assert_png(path)
    ax = figures[0].axes[0]
    line = ax.get_lines()[0]
    assert list(line.get_xdata()) == [0.0, 0.1, 0.3, 0.4]
    assert list(line.get_ydata()) == [0.0, 1.0, 3.0, 4.0]
    assert "1 non-finite dropped" in texts(figures[0])


def test_sweep_2d_full_grid_is_a_mesh(tmp_path, figures):
    path = tmp_path / "grid.png"
    u, w = np.meshgrid([1.0, 2.0, 5.0], [0.0, 1.0, 2.0, 3.0])
    x = np.c_[u.ravel(), w.ravel()][::-1]             # any order of the grid points
    v = x[:, 0] * x[:, 1]
    v[2] = np.nan
    plots.plot_sweep(x, ["k_s", "c_s"], {"v": v, "w": -v}, path)
    assert_png(path)
    mesh = [c for c in figures[0].axes[0].collections if isinstance(c, QuadMesh)]
    assert len(mesh) == 1
    z = mesh[0].get_array()
    assert z.shape == (4, 3) and z.mask.sum() == 1
    assert z[3, 2] == 15.0                            # (u = 5, w = 3) in the right cell


def test_sweep_2d_scattered_is_a_coloured_scatter(tmp_path, figures):
    path = tmp_path / "scatter.png"
    x = np.random.default_rng(1).random((25, 2))
    v = x.sum(axis=1)
    v[0] = np.inf
    plots.plot_sweep(x, ["k_s", "c_s"], {"v": v}, path)
    assert_png(path)
    ax = figures[0].axes[0]
    assert not any(isinstance(c, QuadMesh) for c in ax.collections)
    coloured = ax.collections[0]
    assert len(coloured.get_array()) == 24            # the finite ones, coloured
    assert "not finite (1)" in texts(figures[0])
    assert len(figures[0].axes) == 2                  # the panel and its colorbar


def test_sweep_2d_duplicates_are_not_a_grid(tmp_path, figures):
    # 2 x 2 unique values and 4 points, but (0, 0) twice and (1, 1) missing
    x = [[0, 0], [0, 0], [1, 0], [0, 1]]
    plots.plot_sweep(x, ["a", "b"], {"v": [1, 2, 3, 4]}, tmp_path / "dup.png")
    assert_png(tmp_path / "dup.png", min_bytes=2000)
    assert not any(isinstance(c, QuadMesh) for c in figures[0].axes[0].collections)


@pytest.mark.parametrize("x, names, y, match", [
    (np.zeros((4, 3)), ["a", "b", "c"], {}, "d = 1 or 2"),
    (np.zeros((2, 2, 2)), ["a", "b"], {}, "d = 1 or 2"),
    (np.zeros((4, 2)), ["a"], {}, "names has 1 entries"),
    (np.zeros((4, 1)), ["a"], {"m": [1, 2, 3]}, r"y\['m'\] has 3 values, x has 4 rows"),
])
def test_sweep_bad_arguments_raise(tmp_path, x, names, y, match):
    with pytest.raises(ValueError, match=match):
        plots.plot_sweep(x, names, y, tmp_path / "s.png")
    assert not (tmp_path / "s.png").exists()


def test_many_calls_leave_no_figures(tmp_path):
    # pyplot figures are the leak to guard against: a long study writes hundreds of plots
    for i in range(20):
        plots.plot_hypervolume([1, 2], [0.1, 0.2], tmp_path / "hv.png")
        assert plt.get_fignums() == []
