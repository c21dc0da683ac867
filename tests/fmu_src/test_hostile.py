"""A host's misuse of the FMI API must not crash the FMU's host, and must get FMI's status.

``tests/fmu_src/hostile_host.c`` is a C host (no libpython, empty environment, as a Modelica tool or a
co-simulation engine runs an FMU) that makes each call sequence of a buggy or malicious host
in its own process: NULL, garbage, freed and foreign instance and FMU state handles, NULL
output and array pointers, wrong array lengths, freeing twice, every call in every state the
FMI 2.0 / 3.0 state machines do not allow it in, damaged serialized states, the functions and
interfaces this FMU does not have. It counts the processes killed by a signal (crashes), the
ones that hang, and every status that is not the one the FMI standard requires (a refusal is
fmi2Error / fmi3Error and must have been logged although the instance was made with
``loggingOn = false``). Eight threads at once use and free their own instances too. Before
the FMU's entry guard (the shims), 28 to 29 of 60 FMI 2.0 sequences crashed or hung (a double
free of a Python object crashes, hangs or passes at random) and 33 of 58 FMI 3.0 ones
crashed; 79 and 70 statuses were not FMI's.
"""
from __future__ import annotations

import re
import subprocess
import zipfile
from pathlib import Path

import pytest

from fmu_src import chost, shim

pytestmark = pytest.mark.slow

HERE = Path(__file__).parent
needs_cc = pytest.mark.skipif(shim.compiler() is None, reason="no C compiler")


@pytest.fixture(scope="module")
def hostile(tmp_path_factory) -> Path:
    """The hostile host, compiled."""
    exe = tmp_path_factory.mktemp("hostile") / "hostile_host"
    proc = subprocess.run([shim.compiler(), "-std=c11", "-O1", "-Wall", "-Wextra", "-Werror",
                           f"-I{shim.fmi_headers()}", "-o", str(exe), str(HERE / "hostile_host.c"),
                           "-ldl", "-lpthread"], capture_output=True, text=True)
    assert proc.returncode == 0, proc.stderr
    return exe


def run_hostile(exe: Path, fmu: Path, unzipped: Path) -> tuple[dict, str]:
    """Run every case of the hostile host on ``fmu``: its summary counts and its report."""
    from fmpy import read_model_description
    with zipfile.ZipFile(fmu) as z:
        z.extractall(unzipped)
    md = read_model_description(str(fmu))
    version = int(md.fmiVersion[0])
    binary = unzipped / "binaries" / {2: "linux64", 3: "x86_64-linux"}[version] / "HalfCarSeat.so"
    if not (binary.parent / shim.INNER_NAME).is_file():
        pytest.skip("FMU built without the native shim")
    vr = {v.name: v.valueReference for v in md.modelVariables}
    token = md.guid if version == 2 else md.instantiationToken
    proc = subprocess.run([str(exe), str(version), str(binary),
                           chost.resource_location(version, unzipped / "resources"), token,
                           str(vr["m_p"]), str(vr["a_p_absmax"]), str(vr["road_file"])],
                          capture_output=True, text=True, env={}, timeout=600)
    summary = re.search(r"summary version \d cases (\d+) crashes (\d+) hangs (\d+) wrong (\d+)",
                        proc.stdout)
    assert summary, proc.stdout[-2000:] + proc.stderr[-2000:]
    print(summary.group(0))  # shown with pytest -s
    counts = dict(zip(("cases", "crashes", "hangs", "wrong"), map(int, summary.groups())))
    bad = "\n".join(line for line in proc.stdout.splitlines()
                    if line.startswith(("crash", "hang", "died")) or line.endswith("WRONG"))
    assert (proc.returncode == 0) == (counts["crashes"] + counts["hangs"] + counts["wrong"] == 0)
    return counts, bad


@needs_cc
@pytest.mark.parametrize("kind", ["fmi2", "fmi3"])
def test_no_call_sequence_of_a_hostile_host_crashes_the_fmu(hostile, fmu_path, fmu3_path, tmp_path,
                                                            kind):
    fmu = {"fmi2": fmu_path, "fmi3": fmu3_path}[kind]
    counts, bad = run_hostile(hostile, fmu, tmp_path / "fmu")
    assert counts["cases"] >= 50  # the whole list ran
    assert counts["crashes"] == 0, bad
    assert counts["hangs"] == 0, bad
    assert counts["wrong"] == 0, bad


FMPY_DERIVATIVES = """
import ctypes, sys
from fmpy import extract, read_model_description
from fmpy.fmi1 import FMICallException
from fmpy.fmi3 import FMU3Model
md = read_model_description(sys.argv[1])
m = FMU3Model(guid=md.guid, unzipDirectory=extract(sys.argv[1], sys.argv[2]),
              modelIdentifier=md.modelExchange.modelIdentifier, instanceName="early")
seen = []
m.instantiate(logMessage=lambda env, status, category, message: seen.append((status, message.decode())))
x = (ctypes.c_double * 64)()
try:
    m.getContinuousStateDerivatives(x, 10)  # before fmi3EnterInitializationMode
    print("status 0")
except FMICallException as e:
    print("status", e.status)
print([text for status, text in seen if status >= 3])
m.freeInstance()
"""


def test_derivatives_before_initialization_are_refused_in_an_fmpy_host(fmu3_path, tmp_path):
    """fmpy's own process (Python runs the model): before the guard, a segfault (rc 139)."""
    import sys
    proc = subprocess.run([sys.executable, "-c", FMPY_DERIVATIVES, str(fmu3_path), str(tmp_path / "x")],
                          capture_output=True, text=True, timeout=300)
    assert proc.returncode == 0, proc.stderr[-2000:]
    lines = proc.stdout.splitlines()
    assert lines[0] == "status 3"
    assert "fmi3GetContinuousStateDerivatives is not allowed in Instantiated" in lines[1]
