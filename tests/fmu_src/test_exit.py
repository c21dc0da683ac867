"""A host that loads the FMU exits cleanly: no use of freed memory at exit (valgrind)."""
from __future__ import annotations

import os
import shutil
import subprocess
import sys
import textwrap

import pytest

pytestmark = pytest.mark.valgrind

HOST = textwrap.dedent("""
    import sys
    from fmpy import extract, read_model_description
    from fmpy.fmi2 import FMU2Slave
    md = read_model_description(sys.argv[1])
    fmu = FMU2Slave(guid=md.guid, unzipDirectory=extract(sys.argv[1], sys.argv[2]),
                    modelIdentifier=md.coSimulation.modelIdentifier, instanceName="exit")
    fmu.instantiate()
    fmu.setupExperiment(startTime=0.0)
    fmu.enterInitializationMode()
    fmu.exitInitializationMode()
    fmu.doStep(0.0, 0.05)
    fmu.terminate()
    fmu.freeInstance()
""")


@pytest.mark.skipif(shutil.which("valgrind") is None, reason="valgrind is not installed")
def test_no_invalid_access_in_the_binary_at_exit(fmu_path, tmp_path):
    # pythonfmu's exit-time finalizePythonInterpreter releases a static shared_ptr that has
    # already been destroyed (fmu_src/pythonfmu_fixes.py); the slave's atexit release prevents it.
    script = tmp_path / "host.py"
    script.write_text(HOST)
    env = {**os.environ, "HALFCAR_NUMBA": "0"}  # keep valgrind's run short
    p = subprocess.run(["valgrind", "--error-limit=no", sys.executable, str(script), str(fmu_path),
                        str(tmp_path / "unzipped")],
                       capture_output=True, text=True, env=env, timeout=600)
    assert p.returncode == 0, p.stderr[-2000:]
    blocks = p.stderr.split("==\n")
    bad = [b for b in blocks if ("Invalid" in b or "free'd" in b)
           and ("HalfCarSeat.so" in b or "pythonfmu" in b)]
    assert not bad, bad[0][-3000:]
