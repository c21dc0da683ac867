"""The FMU's native binary (``fmu_src/native``): flags, hosts with and without Python, builds.

The cross-tool runs (the C host with an empty environment, Model Exchange loops, other
Python versions, no libpython) are checks of ``python -m fmu_src validate`` and run in
``test_validate.py``; here are the properties those runs cannot isolate.
"""
from __future__ import annotations

import ctypes
import os
import re
import shutil
import subprocess
import sys
import textwrap
import zipfile
from pathlib import Path

import pytest

from fmu_src import build, chost, reference, shim

_REF = reference.load()
#: MODEL.md's max |a_p| for the un-optimized design (the FMU's defaults)
_A_P_ABSMAX = float(_REF.printed["unoptimized"]["a_p_absmax"])

needs_cc = pytest.mark.skipif(shim.compiler() is None, reason="no C compiler")

#: A stand-in for pythonfmu3's library that computes nothing and writes no output flag,
#: except where told to (``FAKE_NEED``), so the shim's own writes can be seen.
FAKE_INNER = textwrap.dedent("""
    #include "fmi3Functions.h"
    static int dummy;
    int fake_need = 0;
    fmi3Instance fmi3InstantiateModelExchange(fmi3String a, fmi3String b, fmi3String c, fmi3Boolean d,
                                              fmi3Boolean e, fmi3InstanceEnvironment f,
                                              fmi3LogMessageCallback g) { return &dummy; }
    fmi3Instance fmi3InstantiateCoSimulation(fmi3String a, fmi3String b, fmi3String c, fmi3Boolean d,
                                             fmi3Boolean e, fmi3Boolean f, fmi3Boolean g,
                                             const fmi3ValueReference h[], size_t i,
                                             fmi3InstanceEnvironment j, fmi3LogMessageCallback k,
                                             fmi3IntermediateUpdateCallback l) { return &dummy; }
    fmi3Status fmi3EnterInitializationMode(fmi3Instance i, fmi3Boolean a, fmi3Float64 b, fmi3Float64 c,
                                           fmi3Boolean d, fmi3Float64 e) { return fmi3OK; }
    fmi3Status fmi3ExitInitializationMode(fmi3Instance i) { return fmi3OK; }
    fmi3Status fmi3EnterContinuousTimeMode(fmi3Instance i) { return fmi3OK; }
    fmi3Status fmi3EnterEventMode(fmi3Instance i) { return fmi3OK; }
    fmi3Status fmi3SetTime(fmi3Instance i, fmi3Float64 t) { return fmi3OK; }
    fmi3Status fmi3SetFloat64(fmi3Instance i, const fmi3ValueReference vr[], size_t n,
                              const fmi3Float64 v[], size_t m) { return fmi3OK; }
    fmi3Status fmi3UpdateDiscreteStates(fmi3Instance i, fmi3Boolean *need, fmi3Boolean *term,
                                        fmi3Boolean *nom, fmi3Boolean *val, fmi3Boolean *def,
                                        fmi3Float64 *next) {
        if (fake_need) *need = fmi3True;
        return fmi3OK;
    }
    fmi3Status fmi3CompletedIntegratorStep(fmi3Instance i, fmi3Boolean n, fmi3Boolean *enter,
                                           fmi3Boolean *term) { return fmi3OK; }
    fmi3Status fmi3DoStep(fmi3Instance i, fmi3Float64 t, fmi3Float64 h, fmi3Boolean n,
                          fmi3Boolean *event, fmi3Boolean *term, fmi3Boolean *early,
                          fmi3Float64 *last) { return fmi3OK; }
""")


def _cc(args):
    proc = subprocess.run([shim.compiler(), *map(str, args)], capture_output=True, text=True)
    assert proc.returncode == 0, proc.stderr


@needs_cc
def test_shim_writes_every_output_flag_whatever_the_library_and_host_preset(tmp_path):
    platform = tmp_path / "binaries" / "x86_64-linux"
    platform.mkdir(parents=True)
    (tmp_path / "fake.c").write_text(FAKE_INNER)
    _cc(["-shared", "-fPIC", f"-I{shim.fmi_headers()}", "-o", platform / shim.INNER_NAME,
         tmp_path / "fake.c"])
    shim.compile_shim(3, platform / "HalfCarSeat.so")
    lib = ctypes.CDLL(str(platform / "HalfCarSeat.so"))
    lib.fmi3InstantiateModelExchange.restype = ctypes.c_void_p
    (tmp_path / "resources").mkdir()  # the shim refuses a resourcePath that is no folder
    lib.fmi3InstantiateModelExchange.restype = lib.fmi3InstantiateCoSimulation.restype = ctypes.c_void_p
    B, D = ctypes.c_bool, ctypes.c_double
    lib.fmi3EnterInitializationMode.argtypes = [ctypes.c_void_p, B, D, D, B, D]
    inst = ctypes.c_void_p(lib.fmi3InstantiateModelExchange(b"x", b"", f"{tmp_path}/resources/".encode(),
                                                            False, False, None, None))
    assert inst, "the shim did not forward instantiate"
    cs = ctypes.c_void_p(lib.fmi3InstantiateCoSimulation(b"y", b"", f"{tmp_path}/resources/".encode(),
                                                         False, False, False, False, None, 0, None,
                                                         None, None))
    assert cs
    for i in (inst, cs):  # the FMI state machine: Event Mode (ME), Step Mode (CS)
        assert lib.fmi3EnterInitializationMode(i, False, 0.0, 1.5, False, 0.0) == 0
        assert lib.fmi3ExitInitializationMode(i) == 0
    for preset in (True, False):
        flags = [B(preset) for _ in range(5)]
        nxt = D(-1.0)
        status = lib.fmi3UpdateDiscreteStates(inst, *map(ctypes.byref, flags), ctypes.byref(nxt))
        assert status == 0
        assert [f.value for f in flags] == [False] * 5 and nxt.value == 0.0
        assert lib.fmi3EnterContinuousTimeMode(inst) == 0
        enter, term = B(preset), B(preset)
        assert lib.fmi3CompletedIntegratorStep(inst, True, ctypes.byref(enter), ctypes.byref(term)) == 0
        assert (enter.value, term.value) == (False, False)
        assert lib.fmi3EnterEventMode(inst) == 0
        event, term, early, last = B(preset), B(preset), B(preset), D(-1.0)
        lib.fmi3DoStep.argtypes = [ctypes.c_void_p, D, D, B] + [ctypes.c_void_p] * 4
        assert lib.fmi3DoStep(cs, 1.5, 0.5, True, ctypes.byref(event), ctypes.byref(term),
                              ctypes.byref(early), ctypes.byref(last)) == 0
        assert (event.value, term.value, early.value) == (False, False, False)
        assert last.value == 1.5  # the library said nothing: no progress is claimed
    # what the library does write comes through
    inner = ctypes.CDLL(str(platform / shim.INNER_NAME), mode=os.RTLD_NOLOAD | os.RTLD_NOW)
    ctypes.c_int.in_dll(inner, "fake_need").value = 1
    flags = [B(False) for _ in range(5)]
    lib.fmi3UpdateDiscreteStates(inst, *map(ctypes.byref, flags), ctypes.byref(D()))
    assert flags[0].value is True


def test_python_host_starts_no_interpreter(fmu_path, tmp_path):
    """In fmpy the shim only loads pythonfmu's library: the host's own Python runs the model."""
    script = textwrap.dedent("""
        import sys
        from fmpy import extract, read_model_description
        from fmpy.fmi2 import FMU2Slave
        md = read_model_description(sys.argv[1])
        vr = {v.name: v.valueReference for v in md.modelVariables}
        fmu = FMU2Slave(guid=md.guid, unzipDirectory=extract(sys.argv[1], sys.argv[2]),
                        modelIdentifier=md.coSimulation.modelIdentifier, instanceName="py")
        fmu.instantiate(loggingOn=True)
        fmu.setupExperiment(startTime=0.0)
        fmu.enterInitializationMode()
        fmu.exitInitializationMode()
        fmu.doStep(0.0, 3.0)
        print(repr(fmu.getReal([vr["a_p_absmax"]])[0]))
        fmu.terminate()
        fmu.freeInstance()
        import os; os._exit(0)
    """)
    proc = subprocess.run([sys.executable, "-c", script, str(fmu_path), str(tmp_path / "x")],
                          capture_output=True, text=True, timeout=300)
    assert proc.returncode == 0, proc.stderr
    assert "started Python" not in proc.stdout + proc.stderr
    # the model ran in this process's Python: MODEL.md's number (reference.toml)
    assert float(proc.stdout.split()[-1]) == pytest.approx(_A_P_ABSMAX, rel=_REF.tolerance)


def test_builds_are_reproducible_and_the_token_follows_the_content(tmp_path):
    a = build.build(tmp_path / "a")
    b = build.build(tmp_path / "b")
    assert a.read_bytes() == b.read_bytes()
    with zipfile.ZipFile(a) as z:
        files = {n: z.read(n) for n in z.namelist()}
        times = {i.date_time for i in z.infolist()}
    assert times == {(1980, 1, 1, 0, 0, 0)}
    md = files["modelDescription.xml"].decode()
    assert "generationDateAndTime" not in md
    token = md.split(' guid="')[1].split('"')[0]
    assert token.startswith("{") and token.endswith("}")
    changed = dict(files, **{"resources/halfcar_core/model.py": files["resources/halfcar_core/model.py"] + b"\n"})
    again = build._stable_description(dict(files), 2).decode()
    other = build._stable_description(changed, 2).decode()
    assert again == md  # the token is a function of the content
    assert other.split(' guid="')[1].split('"')[0] != token


def test_without_a_compiler_the_build_says_so_and_the_fmu_still_runs_in_python(
        tmp_path, monkeypatch, capsys):
    monkeypatch.setattr(shim, "compiler", lambda: None)
    path = build.build(tmp_path)
    note = capsys.readouterr().err.strip().splitlines()
    assert len(note) == 1 and "no C compiler" in note[0] and "Python hosts only" in note[0]
    with zipfile.ZipFile(path) as z:
        names = set(z.namelist())
    assert f"binaries/linux64/{shim.INNER_NAME}" not in names
    assert "resources/python.txt" not in names
    proc = subprocess.run([sys.executable, "-c",
                           "import sys, os; from fmpy import simulate_fmu; "
                           "r = simulate_fmu(sys.argv[1], stop_time=3.0, step_size=3.0, output_interval=3.0, output=['a_p_absmax']); "
                           "print(repr(float(r['a_p_absmax'][-1]))); sys.stdout.flush(); os._exit(0)",
                           str(path)], capture_output=True, text=True, timeout=300)
    assert proc.returncode == 0, proc.stderr
    assert float(proc.stdout.split()[-1]) == pytest.approx(_A_P_ABSMAX, rel=_REF.tolerance)


def test_record_names_this_interpreter():
    text = shim.record(2)
    fields = dict(line.split("=", 1) for line in text.splitlines() if "=" in line and not line.startswith("#"))
    assert fields["version"] == f"{sys.version_info.major}.{sys.version_info.minor}"
    assert Path(fields["home"]) == Path(sys.base_prefix)
    assert fields["requires"] == "3.8" and shim.record(3).count("requires=3.9") == 1
    if fields["libpython"]:
        assert Path(fields["libpython"]).is_file()


@needs_cc
@pytest.mark.valgrind
@pytest.mark.skipif(shutil.which("valgrind") is None, reason="valgrind is not installed")
def test_c_host_exit_is_clean_under_valgrind(fmu_path, tmp_path):
    """The shim starts Python in a C host and releases pythonfmu's state once at exit."""
    exe = chost.compile_host(tmp_path / "host")
    unzipped = tmp_path / "fmu"
    with zipfile.ZipFile(fmu_path) as z:
        z.extractall(unzipped)
    from fmpy import read_model_description
    md = read_model_description(str(fmu_path))
    vr = {v.name: v.valueReference for v in md.modelVariables}
    spec = chost.spec(2, unzipped / "binaries" / "linux64" / "HalfCarSeat.so", unzipped / "resources",
                      md.guid, vr)
    proc = subprocess.run(["valgrind", "--error-limit=no", str(exe), "cs", spec],
                          capture_output=True, text=True, env={"HALFCAR_NUMBA": "0"}, timeout=900)
    assert proc.returncode == 0, proc.stderr[-2000:]
    blocks = proc.stderr.split("==\n")
    bad = [b for b in blocks if ("Invalid" in b or "free'd" in b) and "pythonfmu" in b]
    assert not bad, bad[0][-3000:]


HOST_PY = textwrap.dedent("""
    import ctypes, sys
    lib = ctypes.CDLL(sys.argv[1])
    LOG = ctypes.CFUNCTYPE(None, ctypes.c_void_p, ctypes.c_int, ctypes.c_char_p, ctypes.c_char_p)
    seen = []
    log = LOG(lambda env, status, category, message: seen.append((status, message.decode())))
    f = lib.fmi3InstantiateCoSimulation
    f.restype = ctypes.c_void_p
    f.argtypes = [ctypes.c_char_p] * 3 + [ctypes.c_bool] * 4 + [ctypes.c_void_p, ctypes.c_size_t,
                                                                 ctypes.c_void_p, LOG, ctypes.c_void_p]
    inst = f(b"old", sys.argv[3].encode(), sys.argv[2].encode(), False, True, False, False, None, 0,
             None, log, None)
    print(inst is None, seen)
""")


def test_a_python_host_too_old_for_the_fmu_is_refused_at_instantiate(fmu3_path, tmp_path):
    """A Python 3.8 host (ctypes, as fmpy does) loading the FMI 3.0 FMU, whose code needs 3.9."""
    old = [p for p in chost.other_pythons() if p.version == "3.8"]
    if not old:
        pytest.skip("no Python 3.8 with a shared libpython on this machine")
    with zipfile.ZipFile(fmu3_path) as z:
        z.extractall(tmp_path)
    binary = tmp_path / "binaries" / "x86_64-linux" / "HalfCarSeat.so"
    if not (binary.parent / shim.INNER_NAME).is_file():
        pytest.skip("FMU built without the native shim")
    token = re.search(r'instantiationToken="([^"]+)"',
                      (tmp_path / "modelDescription.xml").read_text()).group(1)
    proc = subprocess.run([str(old[0].executable), "-c", HOST_PY, str(binary),
                           str(tmp_path / "resources") + "/", token],
                          capture_output=True, text=True, timeout=120)
    assert proc.returncode == 0, proc.stderr
    assert proc.stdout.startswith("True "), proc.stdout
    assert "the host's Python 3.8 is not supported by this FMU (3.9 or later needed)" in proc.stdout
    assert "Traceback" not in proc.stderr


def test_generic_validation_of_a_foreign_pythonfmu_fmu_before_and_after_the_shim(tmp_path,
                                                                                test_fmus):
    """``validate --generic`` on a user's FMU: pythonfmu's own binary fails in a C host (it needs
    a Python process); the same FMU finished by ``build.finish`` passes, = fmpy bit for bit."""
    raw = test_fmus["Oscillator"]
    finished = tmp_path / "Oscillator.fmu"
    (tmp_path / "work").mkdir()
    assert build.finish(raw, finished, 2, tmp_path / "work") is None

    def generic(path):
        proc = subprocess.run([sys.executable, "-m", "fmu_src", "validate", "--generic", str(path)],
                              capture_output=True, text=True, timeout=300,
                              cwd=Path(__file__).resolve().parents[2])
        return {ln.split(":")[0].split(" ", 1)[1]: ln.split(" ", 1)[0]
                for ln in proc.stdout.splitlines() if ln.startswith(("PASS", "FAIL", "SKIP"))}, proc

    before, proc = generic(raw)
    assert before["c-host-outputs"] == "FAIL", proc.stdout
    assert "without linking libpython" in proc.stdout
    after, proc = generic(finished)
    assert after["c-host-outputs"] == "PASS" and after["host-exit"] == "PASS", proc.stdout
    # the validator knows no model: pythonfmu's default description of this test FMU lacks
    # ModelStructure/InitialUnknowns, and finishing it changes nothing of that
    assert after["fmpy-validate"] == before["fmpy-validate"] == "FAIL"


INSTANTIATE_PY = textwrap.dedent("""
    # fmi2Instantiate of the FMU's own binary with the arguments a host may pass: what comes
    # back (an instance or NULL) and what the FMU logged, per case.
    import json, sys
    from ctypes import byref
    from fmpy import read_model_description
    from fmpy.fmi2 import (FMU2Slave, fmi2CallbackFunctions, fmi2CallbackLoggerTYPE,
                           fmi2CallbackAllocateMemoryTYPE, fmi2CallbackFreeMemoryTYPE,
                           fmi2CoSimulation, fmi2ModelExchange, calloc, free)
    root = sys.argv[1]
    md = read_model_description(root)
    fmu = FMU2Slave(guid=md.guid, unzipDirectory=root,
                    modelIdentifier=md.coSimulation.modelIdentifier, instanceName="x")
    import ctypes
    seen = []
    # The shim logs ("%s", message): the first vararg travels like a 6th argument (x86-64).
    LOG = ctypes.CFUNCTYPE(None, ctypes.c_void_p, ctypes.c_char_p, ctypes.c_int,
                           ctypes.c_char_p, ctypes.c_char_p, ctypes.c_char_p)
    def logger(env, name, status, category, fmt, arg):
        seen.append(arg.decode() if fmt == b"%s" and arg else fmt.decode())
    keep = LOG(logger)
    cb = fmi2CallbackFunctions()
    cb.logger = ctypes.cast(keep, fmi2CallbackLoggerTYPE)
    cb.allocateMemory = fmi2CallbackAllocateMemoryTYPE(calloc)
    cb.freeMemory = fmi2CallbackFreeMemoryTYPE(free)
    res = root + "/resources"
    cases = {"file:///": ("file://" + res, md.guid, fmi2CoSimulation),
             "file:/": ("file:" + res, md.guid, fmi2CoSimulation),
             "localhost": ("file://localhost" + res, md.guid, fmi2CoSimulation),
             "NULL": (None, md.guid, fmi2CoSimulation),
             "missing": ("file://" + root + "/nowhere", md.guid, fmi2CoSimulation),
             "http": ("http://example.com/r", md.guid, fmi2CoSimulation),
             "guid": ("file://" + res, "{00000000-0000-0000-0000-000000000000}", fmi2CoSimulation),
             "ME": ("file://" + res, md.guid, fmi2ModelExchange)}
    out = {}
    for label, (uri, guid, kind) in cases.items():
        del seen[:]
        c = fmu.fmi2Instantiate(b"x", kind, guid.encode(), uri.encode() if uri else None,
                                byref(cb), False, False)
        out[label] = [bool(c), list(seen)]
        if c:
            fmu.fmi2FreeInstance(c)
    # a NULL array with a count is an error status, not a crash
    c = fmu.fmi2Instantiate(b"x", fmi2CoSimulation, md.guid.encode(), ("file://" + res).encode(),
                            byref(cb), False, False)
    fmu.fmi2EnterInitializationMode(c)  # FMI 2.0 has no values to get before it
    raw = fmu.dll.fmi2GetReal
    raw.restype = ctypes.c_int
    vr = (ctypes.c_uint * 1)(0)
    out["GetReal NULL values"] = raw(ctypes.c_void_p(c), vr, ctypes.c_size_t(1), None)
    out["GetReal NULL refs"] = raw(ctypes.c_void_p(c), None, ctypes.c_size_t(1),
                                   (ctypes.c_double * 1)())
    out["GetReal ok"] = raw(ctypes.c_void_p(c), vr, ctypes.c_size_t(1), (ctypes.c_double * 1)())
    print(json.dumps(out))
""")


def test_instantiate_normalizes_file_uris_and_refuses_bad_arguments_with_a_message(fmu_path,
                                                                                    tmp_path):
    """pythonfmu's library crashed (SIGSEGV, or abort on NULL) on a resource URI other than
    file:///..., and took any GUID and fmuType: the shim normalizes the local forms RFC 8089
    allows and refuses the rest with a logged reason and NULL, as the Reference-FMUs do."""
    import json
    with zipfile.ZipFile(fmu_path) as z:
        z.extractall(tmp_path / "x")
    if not (tmp_path / "x" / "binaries" / "linux64" / shim.INNER_NAME).is_file():
        pytest.skip("FMU built without the native shim")
    proc = subprocess.run([sys.executable, "-c", INSTANTIATE_PY, str(tmp_path / "x")],
                          capture_output=True, text=True, timeout=120)
    assert proc.returncode == 0, proc.stderr[-2000:]
    got = json.loads(proc.stdout.splitlines()[-1])
    for ok in ("file:///", "file:/", "localhost"):
        assert got[ok][0], (ok, got[ok])
    reasons = {"NULL": "fmuResourceLocation is NULL", "missing": "no folder",
               "http": "is not a local file URI", "guid": "guid = '{00000000",
               "ME": "fmuType must be fmi2CoSimulation"}
    for label, text in reasons.items():
        instance, messages = got[label]
        assert not instance and any(text in m for m in messages), (label, got[label])
    assert (got["GetReal NULL values"], got["GetReal NULL refs"], got["GetReal ok"]) == (3, 3, 0)


FMI3_VALUES_PY = textwrap.dedent("""
    # fmi3GetFloat64 with as many values as references, then with a wrong count: the
    # second is fmi3Error and the instance still steps (it was broken before).
    import ctypes, json, re, sys
    root = sys.argv[1]
    token = re.search(r'instantiationToken="([^"]+)"',
                      open(root + "/modelDescription.xml").read()).group(1)
    lib = ctypes.CDLL(root + "/binaries/x86_64-linux/HalfCarSeat.so")
    f = lib.fmi3InstantiateCoSimulation
    f.restype = ctypes.c_void_p
    f.argtypes = [ctypes.c_char_p] * 3 + [ctypes.c_bool] * 4 + [ctypes.c_void_p, ctypes.c_size_t,
                                                                 ctypes.c_void_p] * 1 + [ctypes.c_void_p] * 2
    out = {}
    for label, tok, path in (("wrong token", b"{bogus}", root + "/resources/"),
                             ("no folder", token.encode(), root + "/nowhere/")):
        out[label] = bool(f(b"x", tok, path.encode(), False, False, False, False, None, 0, None,
                            None, None))
    inst = ctypes.c_void_p(f(b"x", token.encode(), (root + "/resources/").encode(), False, False,
                             False, False, None, 0, None, None, None))
    D, B = ctypes.c_double, ctypes.c_bool
    lib.fmi3EnterInitializationMode(inst, B(False), D(0), D(0), B(False), D(0))
    lib.fmi3ExitInitializationMode(inst)
    vr = (ctypes.c_uint * 1)(0)
    vals = (ctypes.c_double * 2)()
    out["one"] = lib.fmi3GetFloat64(inst, vr, ctypes.c_size_t(1), vals, ctypes.c_size_t(1))
    out["two"] = lib.fmi3GetFloat64(inst, vr, ctypes.c_size_t(1), vals, ctypes.c_size_t(2))
    flags = [B() for _ in range(3)]
    out["step"] = lib.fmi3DoStep(inst, D(0.0), D(0.01), B(True), *map(ctypes.byref, flags),
                                 ctypes.byref(D()))
    print(json.dumps(out))
""")


def test_fmi3_binary_refuses_a_wrong_token_a_missing_folder_and_a_wrong_value_count(fmu3_path,
                                                                                   tmp_path):
    import json
    with zipfile.ZipFile(fmu3_path) as z:
        z.extractall(tmp_path)
    if not (tmp_path / "binaries" / "x86_64-linux" / shim.INNER_NAME).is_file():
        pytest.skip("FMU built without the native shim")
    proc = subprocess.run([sys.executable, "-c", FMI3_VALUES_PY, str(tmp_path)],
                          capture_output=True, text=True, timeout=120)
    assert proc.returncode == 0, proc.stderr[-2000:]
    got = json.loads(proc.stdout.splitlines()[-1])
    assert got == {"wrong token": False, "no folder": False, "one": 0, "two": 3, "step": 0}


def test_the_fmus_ship_no_sources_that_would_build_a_binary_without_the_shim(fmu_path, fmu3_path):
    # pythonfmu3 puts its C++ library's sources in sources/ (no buildDescription.xml, no
    # shim): rebuilt from them, the binary would not run in a C host.
    for path in (fmu_path, fmu3_path):
        with zipfile.ZipFile(path) as z:
            assert not [n for n in z.namelist() if n.startswith("sources/")], path.name
