"""Shared fixtures: the FMU is built once per test session from the working tree.

The default run (``python -m pytest``) leaves out the tests marked ``slow`` (whole campaigns,
validations, host processes), ``dask`` (a cluster), ``valgrind`` and ``browser`` (a
headless chromium); ``--all`` runs them too
(what CI runs), as does naming test files or a ``-m`` expression.
"""
from __future__ import annotations

import importlib.util
from pathlib import Path

import pytest

OPTIONAL = ("slow", "dask", "valgrind", "browser")


def pytest_addoption(parser) -> None:
    parser.addoption("--all", action="store_true", default=False,
                     help=f"also the tests marked {', '.join(OPTIONAL)} (what CI runs)")


def pytest_collection_modifyitems(config, items) -> None:
    if (config.getoption("--all") or config.option.markexpr
            or config.args_source != pytest.Config.ArgsSource.TESTPATHS):
        return
    left_out = [i for i in items if any(i.get_closest_marker(m) for m in OPTIONAL)]
    if left_out:
        config.hook.pytest_deselected(items=left_out)
        gone = set(left_out)
        items[:] = [i for i in items if i not in gone]


@pytest.fixture(scope="session")
def fmu_path(tmp_path_factory) -> Path:
    """``HalfCarSeat.fmu`` (FMI 2.0 CS) freshly built by ``fmu_src.build`` into a temp folder."""
    from fmu_src.build import build
    return build(tmp_path_factory.mktemp("fmu"))


@pytest.fixture(scope="session")
def fmu3_path(tmp_path_factory) -> Path:
    """``HalfCarSeat_fmi3.fmu`` (FMI 3.0 ME + CS) freshly built into a temp folder."""
    from fmu_src.build import build_fmi3
    return build_fmi3(tmp_path_factory.mktemp("fmu3"))


def _test_fmus_build():
    """``tests/fmus/build.py`` (a script folder, not a package)."""
    spec = importlib.util.spec_from_file_location("test_fmus_build",
                                                  Path(__file__).parent / "fmus" / "build.py")
    build = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(build)
    return build


class _OnFirstUse(dict):
    """name -> FMU path, each FMU built when a test first asks for it."""

    def __init__(self, make):
        super().__init__()
        self._make = make

    def __missing__(self, name: str) -> Path:
        self[name] = path = self._make(name)
        return path


@pytest.fixture(scope="session")
def test_fmus(tmp_path_factory) -> dict[str, Path]:
    """The test FMUs of ``tests/fmus``, name -> built FMU, each built on first use, once per
    session (per worker process under xdist, into its own temp folder). Shared by the
    session: tests read them, never change them.

    Written in C, compiled with the system ``cc``:
    ``early`` (FMI 2.0): reads its parameters only at enterInitializationMode, as Hopsan's;
    ``typed`` (FMI 3.0): every scalar type and an array in its interface;
    ``adaptive`` (FMI 2.0): a variable-step solver run to the tolerance it is given
    (DefaultExperiment tolerance 1e-9), FMU state get/set;
    ``typed_endless``: ``typed`` with a default stop time of 1e8 s (1e11 internal steps);
    ``adaptive_strict``: ``adaptive`` whose DefaultExperiment asks 1e-14 and steps of 3 s: one
    such doStep is too much work for its solver.

    Written in Python, built by pythonfmu:
    ``Oscillator`` (a damped oscillator, not our model); ``Faulty`` (crashes, exits or hangs
    as a parameter says); ``Slow`` (slow on a cold process).
    """
    build = _test_fmus_build()
    out = tmp_path_factory.mktemp("test_fmus")
    return _OnFirstUse(lambda name: build.build_named(name, out))
