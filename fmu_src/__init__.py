"""Half-car model with a cubic seat spring, and its FMI co-simulation component.

The physics lives in :mod:`fmu_src.model`, road profiles in :mod:`fmu_src.road`; the
pythonfmu slave in :mod:`fmu_src.HalfCarSeat` wraps them. Build with ``python -m fmu_src``.
"""
