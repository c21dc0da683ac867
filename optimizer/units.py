"""Units of what the outputs show, from the FMU's modelDescription.

A measure has its output variable's unit (max, min, absmax, r.m.s. and the final value keep
it); a design variable has its own. Tables and plots name a value by a key: a design
variable, a measure (``a_p_w_rms``), a measure in one scenario (``C20.a_p_w_rms``) or combined
over them (``a_p_w_rms[mean]``); :func:`unit_of` finds the unit of any of them.
Dimensionless values (unit ``1``) and variables without a unit show none.
"""
from __future__ import annotations

import re
from typing import Any, Iterable, Mapping

from .objective import Measure


def units(design_names: Iterable[str], measures: Iterable[Measure],
          variables: Mapping[str, Any], signals: Iterable[str] = ()) -> dict[str, str]:
    """``{design variable, measure or signal name: unit}`` from fmpy's model variables
    (``signals``: outputs shown as they are, a calibration's)."""
    out = {n: _unit(variables.get(n)) for n in design_names}
    out.update((m.name, _unit(variables.get(m.output))) for m in measures)
    out.update((s, _unit(variables.get(s))) for s in signals)
    return {k: u for k, u in out.items() if u}


def _unit(variable) -> str:
    if variable is None:
        return ""
    unit = getattr(variable, "unit", None)
    declared = getattr(variable, "declaredType", None)
    if not unit and declared is not None:
        unit = getattr(declared, "unit", None)
    return "" if unit in (None, "", "1") else str(unit)


def unit_of(key: str, table: Mapping[str, str]) -> str:
    """The unit of a table key (see the module docstring); ``""`` if it has none."""
    base = key.split("[", 1)[0]
    if base not in table and "." in base:
        base = base.split(".", 1)[1]
    return table.get(base, "")


def suffix(key: str, table: Mapping[str, str]) -> str:
    """``" (unit)"`` for a key with a unit, else ``""``."""
    unit = unit_of(key, table)
    return f" ({unit})" if unit else ""


def labelled(key: str, table: Mapping[str, str]) -> str:
    """``key (unit)``, or ``key`` alone without a unit."""
    return key + suffix(key, table)


_POWER = re.compile(r"(?<=[A-Za-z])([23])(?=$|[/.])")
_CARET = re.compile(r"\^([23])(?![\d.])")
_EXPONENT = re.compile(r"(?<=[A-Za-z])(\d+\.\d+)$")
#: A label's trailing unit, ``"seat acc. (m/s2)"``: one word starting with a letter.
_LABEL_UNIT = re.compile(r"\(([A-Za-z][A-Za-z0-9./^*·²³-]*)\)$")


def display(unit: str) -> str:
    """A unit as figures and the page show it, one spelling for the FMU's strings and the
    configs' labels: ``m/s2`` and ``m/s^2`` as ``m/s²``, ``N.s/m`` as ``N·s/m``, ``m/s1.75``
    as ``m/s^1.75`` (files, tables of numbers and printed lines keep the FMU's strings)."""
    unit = _CARET.sub(lambda m: "²" if m.group(1) == "2" else "³", unit)
    unit = _EXPONENT.sub(r"^\1", unit)
    if "^" in unit:
        return unit.replace("N.s", "N·s")
    return _POWER.sub(lambda m: "²" if m.group(1) == "2" else "³", unit).replace(".", "·")


def display_label(label: str) -> str:
    """A label with its trailing ``(unit)`` spelled by :func:`display`: ``"seat acc. (m/s2)"``
    as ``"seat acc. (m/s²)"``; a label without one as it is."""
    return _LABEL_UNIT.sub(lambda m: f"({display(m.group(1))})", label.rstrip())
