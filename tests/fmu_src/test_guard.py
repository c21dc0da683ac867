"""The FMI entry guard of both slaves (fmu_src/slave.py), through the FMUs' binaries.

Each FMI call sequence runs in a child process (tests/fmu_src/fmi_child.py): before the guard, a NaN
step size crashed the host (pythonfmu's over-release on an exception that skipped the
reference balance, then a double free in fmi2FreeInstance), and a crash must be a failed
test, not the end of the session.

Status mapping measured here (fmu_src/slave.py explains it): a refused doStep is fmi2Discard
in FMI 2.0 (pythonfmu cannot return fmi2Error) and fmi3Error in FMI 3.0; any other refused
call is Fatal (the only status an exception can give); every refusal logs why.
"""
from __future__ import annotations

import json
import re
import subprocess
import sys
from pathlib import Path

import pytest

HERE = Path(__file__).parent
OK, WARNING, DISCARD, ERROR, FATAL = range(5)
#: What a refused doStep returns, per FMI version (see the module docstring).
REFUSED_STEP = {"fmi2": DISCARD, "fmi3": ERROR}


@pytest.fixture(params=["fmi2", "fmi3"])
def fmu(request, fmu_path, fmu3_path):
    """(kind, path) of each FMU."""
    return request.param, {"fmi2": fmu_path, "fmi3": fmu3_path}[request.param]


def child(path: Path, tmp_path: Path, scenario: str, *args: str) -> dict:
    """Run ``scenario`` of tests/fmu_src/fmi_child.py on the FMU in a fresh process; its JSON result."""
    p = subprocess.run([sys.executable, str(HERE / "fmi_child.py"), str(path),
                        str(tmp_path / "unzipped"), scenario, *args],
                       capture_output=True, text=True, timeout=300)
    assert p.returncode == 0, (f"child exited with {p.returncode} (negative: killed by that "
                               f"signal)\n{p.stdout[-1000:]}\n{p.stderr[-3000:]}")
    return json.loads(p.stdout.strip().splitlines()[-1])


# -- defect 1: NaN step size ---------------------------------------------------------------------

def test_nan_step_size_is_refused_and_the_host_survives(fmu, tmp_path):
    """Before the guard: fatal, then a segfault in fmi2FreeInstance (FMI 2.0) or at the next
    instance (FMI 3.0)."""
    kind, path = fmu
    r = child(path, tmp_path, "nan_step")
    assert r["status"] == REFUSED_STEP[kind]
    assert any("communicationStepSize = nan must be finite and > 0" in m for m in r["errors"]), r
    assert r["after"] == OK  # refused arguments leave the instance usable
    assert r["peak"] == pytest.approx(6.4617, rel=5e-4)  # MODEL.md, un-optimized max|a_p|


# -- defect 2: communication points --------------------------------------------------------------

_BAD_POINTS: dict = {}

@pytest.mark.parametrize("label,text", [
    ("gap", "currentCommunicationPoint = 0.6 is not the end of the previous step, t = 0.5 (a gap"),
    ("repeat", "currentCommunicationPoint = 0.0 is not the end of the previous step, t = 0.5 (a repeated step"),
    ("back", "currentCommunicationPoint = 0.25 is not the end of the previous step, t = 0.5 (a step back"),
    ("zero", "communicationStepSize = 0.0 must be finite and > 0"),
    ("negative", "communicationStepSize = -0.1 must be finite and > 0"),
    ("inf", "communicationStepSize = inf must be finite and > 0"),
    ("nan time", "currentCommunicationPoint = nan is not finite"),
])
def test_bad_communication_point_is_refused_with_a_message(fmu, tmp_path, label, text):
    kind, path = fmu
    if path not in _BAD_POINTS:  # one child per FMU (and session) runs every case
        _BAD_POINTS[path] = child(path, tmp_path, "bad_communication_points")
    r = _BAD_POINTS[path]
    assert r["first"] == OK
    case = r[label]
    assert case["status"] == REFUSED_STEP[kind], case
    prefix = "fmi2DoStep: " if kind == "fmi2" else "fmi3DoStep: "
    assert any(m.startswith(prefix) and text in m for m in case["messages"]), case["messages"]
    assert case["unchanged"]
    # after the refusals the instance continues from t = 0.5 exactly as if none had happened
    assert r["continue"] == OK
    assert r["end"] == r["clean_end"]


# -- every exception path balances pythonfmu's references --------------------------------------

def test_reference_counts_survive_a_refused_call(fmu, tmp_path):
    """The wrapper over-releases the slave, its class and its log queue on every exception
    (fmu_src/pythonfmu_fixes.py). Measured with the balance off: each count drops by exactly 1 (so the
    installed wrapper version needs it: pythonfmu_fixes.FIXED_IN must not exclude it); with the balance
    on: unchanged, and freeing the instance frees the slave (no leak either)."""
    kind, path = fmu
    off = child(path, tmp_path, "refcounts", "off")
    assert off["refused"] == FATAL
    assert [b - a for b, a in zip(off["before"], off["after_refused"])] == [1, 1, 1], off
    on = child(path, tmp_path, "refcounts", "on")
    assert on["refused"] == FATAL
    assert on["after_refused"] == on["before"], on
    assert on["freed"]
    assert on["peak"] == pytest.approx(6.4617, rel=5e-4)


def test_an_internal_error_is_balanced_too(fmu, tmp_path):
    """An exception that is not a refusal (a malformed FMU state: right fields, wrong type)
    takes the guard's generic path: logged, balanced, fatal; the host frees and goes on."""
    kind, path = fmu
    r = child(path, tmp_path, "bad_state")
    assert r["status"] == FATAL
    assert r["after"] == r["before"]
    assert r["freed"]
    assert any("SetFMUState failed: TypeError" in m or "SetFMUstate failed: TypeError" in m
               for m in r["errors"]), r["errors"]
    assert r["peak"] == pytest.approx(6.4617, rel=5e-4)


# -- the guard covers every entry point --------------------------------------------------------

def _called_by_pythonfmu3() -> set[str]:
    """Method names pythonfmu3's C++ wrapper calls on the slave (from its shipped source)."""
    import pythonfmu3
    src = Path(pythonfmu3.__file__).parent / "pythonfmu-export/src/pythonfmu/PySlaveInstance.cpp"
    return set(re.findall(r'PyObject_CallMethod\(pInstance_, "(\w+)"', src.read_text()))


def _called_by_pythonfmu() -> set[str]:
    """Method names in pythonfmu's binary (it ships no source): the strings that name a
    method of pythonfmu's Fmi2Slave or of our slave."""
    import pythonfmu
    from pythonfmu.fmi2slave import Fmi2Slave
    lib = Path(pythonfmu.__file__).parent / "resources/binaries/linux64/libpythonfmu-export.so"
    strings = set(re.findall(rb"[a-z_][a-z0-9_]{3,}", lib.read_bytes()))
    return {s.decode() for s in strings} & (set(dir(Fmi2Slave)) | {"do_step"})


#: Called on the class, not an instance: no instance to guard (the state decoder never raises).
ON_THE_CLASS = {"_fmu_state_to_bytes", "_fmu_state_from_bytes"}


@pytest.mark.parametrize("kind", ["fmi2", "fmi3"])
def test_every_entry_point_runs_through_the_guard(kind):
    if kind == "fmi2":
        from fmu_src.HalfCarSeat import HalfCarSeat
        called = _called_by_pythonfmu()
    else:
        from fmu_src.HalfCarSeat_fmi3 import HalfCarSeat
        called = _called_by_pythonfmu3()
    assert {"do_step", "set_real" if kind == "fmi2" else "set_float64"} <= called  # sanity
    unguarded = sorted(n for n in called - ON_THE_CLASS
                       if not hasattr(getattr(HalfCarSeat, n, None), "fmi_entry"))
    assert not unguarded


def test_state_decoder_never_raises():
    from fmu_src.slave import SlaveBase
    assert "__invalid_fmu_state__" in SlaveBase._fmu_state_from_bytes(b"\xff not json")
    assert "__invalid_fmu_state__" in SlaveBase._fmu_state_from_bytes(b"[1, 2]")


def test_wrong_mode_is_refused_and_named():
    """The state machine at the Python level: a doStep before initialization is refused
    with the mode named; a set after terminate raises (Fatal in the binary)."""
    from fmu_src.HalfCarSeat_fmi3 import HalfCarSeat
    s = HalfCarSeat(instance_name="modes")
    assert s.do_step(0.0, 0.1).status == ERROR
    assert "fmi3DoStep is not allowed in mode 'instantiated'" in s.log_queue[-1].msg
    s.enter_initialization_mode()
    s.exit_initialization_mode()
    assert s.do_step(0.0, 0.1).status == OK
    s.terminate()
    with pytest.raises(ValueError, match="fmi3SetFloat64 is not allowed in mode 'terminated'"):
        s.set_float64([24], [0.0])


def test_version_gate_of_the_workaround(monkeypatch):
    from fmu_src import pythonfmu_fixes
    from fmu_src.HalfCarSeat import HalfCarSeat as Two
    from fmu_src.HalfCarSeat_fmi3 import HalfCarSeat as Three
    import pythonfmu
    import pythonfmu3
    assert pythonfmu_fixes.wrapper_of(Two(instance_name="v")) == ("pythonfmu", pythonfmu.__version__)
    assert pythonfmu_fixes.wrapper_of(Three(instance_name="v")) == ("pythonfmu3", pythonfmu3.__version__)
    assert pythonfmu_fixes.over_releases("pythonfmu", "0.7.0")  # no fixed release known
    assert pythonfmu_fixes.over_releases("pythonfmu3", "0.3.4")
    assert not pythonfmu_fixes.over_releases("somethingelse", "1.0")
    monkeypatch.setitem(pythonfmu_fixes.FIXED_IN, "pythonfmu", "0.7.2")
    assert pythonfmu_fixes.over_releases("pythonfmu", "0.7.1")
    assert not pythonfmu_fixes.over_releases("pythonfmu", "0.7.2")
    assert not pythonfmu_fixes.over_releases("pythonfmu", "0.10.0")


def test_an_exception_is_balanced_once_however_deep(monkeypatch):
    """pythonfmu3's to_xml calls the (guarded) getters from inside another entry: an exception
    crossing two guards must be balanced once (twice would leak, not at all would crash)."""
    from fmu_src import pythonfmu_fixes
    from fmu_src.slave import Mode, Refused, SlaveBase, entry
    balanced = []
    monkeypatch.setattr(pythonfmu_fixes, "balance_fatal_release", balanced.append)

    class Toy(SlaveBase):
        def __init__(self):
            self.logged = []

        def log(self, msg, status=None):
            self.logged.append(msg)

        @entry()
        def inner_bug(self):
            raise RuntimeError("boom")

        @entry()
        def inner_refusal(self):
            raise Refused("no")

        @entry()
        def outer(self, which):
            getattr(self, which)()

    for which, raised in (("inner_bug", RuntimeError), ("inner_refusal", ValueError)):
        toy = Toy()
        with pytest.raises(raised):
            toy.outer(which)
        assert balanced == [toy]
        assert toy._mode == Mode.ERROR and len(toy.logged) == 1, toy.logged
        balanced.clear()
