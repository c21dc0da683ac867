"""Shared fixtures: the FMU is built once per test session from the working tree."""
from __future__ import annotations

from pathlib import Path

import pytest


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
