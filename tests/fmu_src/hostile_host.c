/* A hostile FMI host: every call sequence a buggy or malicious host can make, each in its own
 * process, counted. Run by tests/fmu_src/test_hostile.py with an empty environment.
 *
 * usage: hostile_host VERSION LIBRARY RESOURCES TOKEN VR_PARAMETER VR_OUTPUT VR_STRING [CASE...]
 *   VERSION 2 or 3; RESOURCES a file:// URI (FMI 2.0) or a path ending in '/' (FMI 3.0);
 *   VR_PARAMETER a Real parameter that must be > 0 (setting it to -1 is refused by the FMU),
 *   VR_OUTPUT a Real output, VR_STRING a String parameter. CASE: run only the cases whose
 *   name starts with it.
 *
 * The parent first runs the "cold" cases (instantiate is the first FMI call of the process),
 * then loads the FMU and makes one ordinary run (Python starts, the model compiles), then
 * forks once per case. A case checks the status of each call against what the FMI standard
 * requires, and that a refusal was logged (every instance is made with loggingOn = false:
 * errors must reach the logger whatever the debug flag). Output, one line each:
 *   check <case> <call> got <status> want <status> ok|WRONG
 *   crash <case> signal <n>        (the case's process was killed: SIGSEGV, SIGABRT, ...)
 *   hang <case>                    (no end within CASE_SECONDS)
 *   summary version <v> cases <n> crashes <c> hangs <h> wrong <w>
 * Exit status: 0 when crashes, hangs and wrong statuses are all 0, else 1; 2 usage. */
#define _POSIX_C_SOURCE 200809L
#include <dlfcn.h>
#include <pthread.h>
#include <signal.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <sys/wait.h>
#include <unistd.h>

#include "fmi2FunctionTypes.h"
#include "fmi3FunctionTypes.h"

#define CASE_SECONDS 30
#define REFUSED_STEP_2 (-2) /* FMI 2.0 doStep arguments: Discard (pythonfmu) or Error */
#define NOT_NULL (-3)
#define IS_NULL (-4)

static int version;
static const char *lib_path, *resources, *token;
static unsigned int vr_param, vr_out, vr_string;
static void *lib;
static const char *current;
static int errors_logged;

/* ---- plumbing ------------------------------------------------------------------------ */

static void *sym(const char *name) {
    if (!lib) lib = dlopen(lib_path, RTLD_NOW | RTLD_LOCAL);
    void *f = lib ? dlsym(lib, name) : NULL;
    if (!f) {
        printf("check %s load-%s got 0 want 1 WRONG\n", current, name);
        fflush(stdout);
        _exit(3);
    }
    return f;
}
#define F(name) ((name##TYPE *)sym(#name))

static void report(const char *call, int got, int want) {
    int ok = want == REFUSED_STEP_2 ? (got == fmi2Discard || got == fmi2Error) : got == want;
    printf("check %s %s got %d want %d %s\n", current, call, got, want, ok ? "ok" : "WRONG");
    fflush(stdout);
}

/* A status; a refusal (Error, Fatal) must also have been logged since the last check. */
static void expect(const char *call, int got, int want) {
    report(call, got, want);
    if (want == 3 || want == 4 || want == REFUSED_STEP_2) {
        char what[128];
        snprintf(what, sizeof what, "%s-logged", call);
        report(what, errors_logged > 0, 1);
    }
    errors_logged = 0;
}

/* A refusal with no instance to log to (NULL or freed instance). */
static void expect_silent(const char *call, int got, int want) {
    report(call, got, want);
    errors_logged = 0;
}

static void expect_pointer(const char *call, const void *p, int want) {
    report(call, p ? NOT_NULL : IS_NULL, want);
    errors_logged = 0;
}

/* A precondition of the case (not what it tests): the case stops if it fails. */
static void need(const char *what, int ok) {
    if (!ok) {
        report(what, 0, 1);
        fflush(stdout);
        _exit(0);
    }
}

static void logger2(fmi2ComponentEnvironment env, fmi2String name, fmi2Status status, fmi2String category,
                    fmi2String message, ...) {
    (void)env;
    if (status >= fmi2Error) errors_logged++;
    /* the message is printed as text, never used as a format */
    fprintf(stderr, "[%s %d %s] %s\n", name ? name : "(null)", status, category ? category : "(null)",
            message ? message : "(null)");
}
static void log3(fmi3InstanceEnvironment env, fmi3Status status, fmi3String category, fmi3String message) {
    (void)env;
    if (status >= fmi3Error) errors_logged++;
    fprintf(stderr, "[fmi3 %d %s] %s\n", status, category ? category : "(null)", message ? message : "(null)");
}

static fmi2CallbackFunctions callbacks2 = {logger2, calloc, free, NULL, NULL};

/* ---- FMI 2.0 helpers ----------------------------------------------------------------- */

static fmi2Component inst2(void) {
    fmi2Component c = F(fmi2Instantiate)("hostile", fmi2CoSimulation, token, resources, &callbacks2, fmi2False,
                                         fmi2False);
    need("fmi2Instantiate", c != NULL);
    errors_logged = 0;
    return c;
}

static fmi2Component init2(void) {
    fmi2Component c = inst2();
    need("fmi2SetupExperiment", F(fmi2SetupExperiment)(c, fmi2False, 0.0, 0.0, fmi2False, 0.0) == fmi2OK);
    need("fmi2EnterInitializationMode", F(fmi2EnterInitializationMode)(c) == fmi2OK);
    need("fmi2ExitInitializationMode", F(fmi2ExitInitializationMode)(c) == fmi2OK);
    return c;
}

/* An instance that returned fmi2Fatal (a refused parameter value: pythonfmu can only say Fatal). */
static fmi2Component fatal2(void) {
    fmi2Component c = inst2();
    double bad = -1.0;
    need("fatal-by-SetReal", F(fmi2SetReal)(c, &vr_param, 1, &bad) == fmi2Fatal);
    errors_logged = 0;
    return c;
}

static size_t blob2(fmi2Component c, fmi2Byte **out) {
    fmi2FMUstate s = NULL;
    size_t n = 0;
    need("fmi2GetFMUstate", F(fmi2GetFMUstate)(c, &s) == fmi2OK && s);
    need("fmi2SerializedFMUstateSize", F(fmi2SerializedFMUstateSize)(c, s, &n) == fmi2OK && n > 0);
    *out = malloc(n);
    need("fmi2SerializeFMUstate", F(fmi2SerializeFMUstate)(c, s, *out, n) == fmi2OK);
    F(fmi2FreeFMUstate)(c, &s);
    return n;
}

/* ---- FMI 3.0 helpers ----------------------------------------------------------------- */

static fmi3Instance cs3(void) {
    fmi3Instance i = F(fmi3InstantiateCoSimulation)("hostile", token, resources, fmi3False, fmi3False, fmi3False,
                                                    fmi3False, NULL, 0, NULL, log3, NULL);
    need("fmi3InstantiateCoSimulation", i != NULL);
    errors_logged = 0;
    return i;
}

static fmi3Instance me3(void) {
    fmi3Instance i = F(fmi3InstantiateModelExchange)("hostile", token, resources, fmi3False, fmi3False, NULL, log3);
    need("fmi3InstantiateModelExchange", i != NULL);
    errors_logged = 0;
    return i;
}

static void init3(fmi3Instance i) {
    need("fmi3EnterInitializationMode",
         F(fmi3EnterInitializationMode)(i, fmi3False, 0.0, 0.0, fmi3False, 0.0) == fmi3OK);
    need("fmi3ExitInitializationMode", F(fmi3ExitInitializationMode)(i) == fmi3OK);
}

/* A Model Exchange instance in Continuous-Time Mode. */
static fmi3Instance ct3(void) {
    fmi3Instance i = me3();
    init3(i);
    fmi3Boolean a, b, c, d, e;
    fmi3Float64 t;
    need("fmi3UpdateDiscreteStates", F(fmi3UpdateDiscreteStates)(i, &a, &b, &c, &d, &e, &t) == fmi3OK);
    need("fmi3EnterContinuousTimeMode", F(fmi3EnterContinuousTimeMode)(i) == fmi3OK);
    return i;
}

static fmi3Instance fatal3(void) {
    fmi3Instance i = cs3();
    double bad = -1.0;
    need("fatal-by-SetFloat64", F(fmi3SetFloat64)(i, &vr_param, 1, &bad, 1) == fmi3Fatal);
    errors_logged = 0;
    return i;
}

static size_t states3(fmi3Instance i) {
    size_t n = 0;
    need("fmi3GetNumberOfContinuousStates", F(fmi3GetNumberOfContinuousStates)(i, &n) == fmi3OK && n > 0 && n < 64);
    return n;
}

static size_t blob3(fmi3Instance i, fmi3Byte **out) {
    fmi3FMUState s = NULL;
    size_t n = 0;
    need("fmi3GetFMUState", F(fmi3GetFMUState)(i, &s) == fmi3OK && s);
    need("fmi3SerializedFMUStateSize", F(fmi3SerializedFMUStateSize)(i, s, &n) == fmi3OK && n > 0);
    *out = malloc(n);
    need("fmi3SerializeFMUState", F(fmi3SerializeFMUState)(i, s, *out, n) == fmi3OK);
    F(fmi3FreeFMUState)(i, &s);
    return n;
}

static fmi3Status step3(fmi3Instance i, double t, double h) {
    fmi3Boolean a, b, c;
    fmi3Float64 last;
    return F(fmi3DoStep)(i, t, h, fmi3True, &a, &b, &c, &last);
}

/* ---- the cases ------------------------------------------------------------------------ */

typedef struct {
    const char *name;
    int version;
    int cold; /* run in a process where nothing was loaded before */
    void (*run)(void);
} Case;

#define OK 0
#define DISCARD 2
#define ERR 3
#define FATAL 4

/* Garbage where an FMU state or instance is expected: readable memory that is not one. */
static double garbage[64] = {1.0, 2.0, 3.0};

/* FMI 2.0: calls on a NULL instance */
static void n2_setup(void) { expect_silent("fmi2SetupExperiment", F(fmi2SetupExperiment)(NULL, 0, 0, 0, 0, 0), ERR); }
static void n2_enter(void) { expect_silent("fmi2EnterInitializationMode", F(fmi2EnterInitializationMode)(NULL), ERR); }
static void n2_exit(void) { expect_silent("fmi2ExitInitializationMode", F(fmi2ExitInitializationMode)(NULL), ERR); }
static void n2_step(void) { expect_silent("fmi2DoStep", F(fmi2DoStep)(NULL, 0.0, 0.1, fmi2True), ERR); }
static void n2_terminate(void) { expect_silent("fmi2Terminate", F(fmi2Terminate)(NULL), ERR); }
static void n2_reset(void) { expect_silent("fmi2Reset", F(fmi2Reset)(NULL), ERR); }
static void n2_free(void) { F(fmi2FreeInstance)(NULL); report("fmi2FreeInstance-survived", 1, 1); }
static void n2_get(void) {
    double v;
    expect_silent("fmi2GetReal", F(fmi2GetReal)(NULL, &vr_out, 1, &v), ERR);
}
static void n2_set(void) {
    double v = 1.0;
    expect_silent("fmi2SetReal", F(fmi2SetReal)(NULL, &vr_param, 1, &v), ERR);
}
static void n2_getstate(void) {
    fmi2FMUstate s = NULL;
    expect_silent("fmi2GetFMUstate", F(fmi2GetFMUstate)(NULL, &s), ERR);
}
static void n2_debug(void) { expect_silent("fmi2SetDebugLogging", F(fmi2SetDebugLogging)(NULL, fmi2True, 0, NULL), ERR); }
static void n2_status(void) {
    fmi2Real t;
    expect_silent("fmi2GetRealStatus", F(fmi2GetRealStatus)(NULL, fmi2LastSuccessfulTime, &t), ERR);
}
static void g2_garbage_instance(void) {
    expect_silent("fmi2DoStep", F(fmi2DoStep)((fmi2Component)garbage, 0.0, 0.1, fmi2True), ERR);
    expect_silent("fmi2Terminate", F(fmi2Terminate)((fmi2Component)garbage), ERR);
    F(fmi2FreeInstance)((fmi2Component)garbage);
    report("fmi2FreeInstance-survived", 1, 1);
}

/* FMI 2.0: instantiate */
static void i2_null_name(void) {
    expect_pointer("fmi2Instantiate", F(fmi2Instantiate)(NULL, fmi2CoSimulation, token, resources, &callbacks2,
                                                         fmi2False, fmi2False), IS_NULL);
}
static void i2_null_functions(void) {
    expect_pointer("fmi2Instantiate", F(fmi2Instantiate)("hostile", fmi2CoSimulation, token, resources, NULL,
                                                         fmi2False, fmi2False), IS_NULL);
}
static void i2_null_guid(void) {
    expect_pointer("fmi2Instantiate", F(fmi2Instantiate)("hostile", fmi2CoSimulation, NULL, resources, &callbacks2,
                                                         fmi2False, fmi2False), IS_NULL);
}
static void i2_null_logger(void) {
    /* no logger: the instance works, nothing is logged and nothing crashes */
    static fmi2CallbackFunctions none = {NULL, calloc, free, NULL, NULL};
    fmi2Component c = F(fmi2Instantiate)("hostile", fmi2CoSimulation, token, resources, &none, fmi2False, fmi2True);
    need("fmi2Instantiate", c != NULL);
    expect_silent("fmi2DoStep-instantiated", F(fmi2DoStep)(c, 0.0, 0.1, fmi2True), ERR);
    double bad = -1.0;
    expect_silent("fmi2SetReal-refused", F(fmi2SetReal)(c, &vr_param, 1, &bad), FATAL);
    F(fmi2FreeInstance)(c);
}
static void i2_model_exchange(void) {
    expect_pointer("fmi2Instantiate", F(fmi2Instantiate)("hostile", fmi2ModelExchange, token, resources,
                                                         &callbacks2, fmi2False, fmi2False), IS_NULL);
}

/* FMI 2.0: pointers */
static void p2_debug_null_categories(void) {
    fmi2Component c = inst2();
    expect("fmi2SetDebugLogging", F(fmi2SetDebugLogging)(c, fmi2True, 2, NULL), ERR);
}
static void p2_debug_null_category(void) {
    fmi2Component c = inst2();
    fmi2String categories[] = {"logAll", NULL};
    expect("fmi2SetDebugLogging", F(fmi2SetDebugLogging)(c, fmi2True, 2, categories), ERR);
}
static void p2_debug_ok(void) {
    fmi2Component c = inst2();
    fmi2String categories[] = {"logStatusError"};
    expect("fmi2SetDebugLogging-on", F(fmi2SetDebugLogging)(c, fmi2True, 1, categories), OK);
    expect("fmi2SetDebugLogging-off", F(fmi2SetDebugLogging)(c, fmi2False, 0, NULL), OK);
    expect("fmi2DoStep-instantiated", F(fmi2DoStep)(c, 0.0, 0.1, fmi2True), ERR);
}
static void p2_getstate_null(void) {
    fmi2Component c = init2();
    expect("fmi2GetFMUstate", F(fmi2GetFMUstate)(c, NULL), ERR);
}
static void p2_setstate_null(void) {
    fmi2Component c = init2();
    expect("fmi2SetFMUstate", F(fmi2SetFMUstate)(c, NULL), ERR);
}
static void p2_setstate_bogus(void) {
    fmi2Component c = init2();
    expect("fmi2SetFMUstate", F(fmi2SetFMUstate)(c, (fmi2FMUstate)garbage), ERR);
    expect("fmi2DoStep-after", F(fmi2DoStep)(c, 0.0, 0.1, fmi2True), OK);
}
static void p2_getstate_bogus_reuse(void) {
    fmi2Component c = init2();
    fmi2FMUstate s = (fmi2FMUstate)garbage; /* "overwrite this state" with one that is not */
    expect("fmi2GetFMUstate", F(fmi2GetFMUstate)(c, &s), ERR);
}
static void p2_freestate_null(void) {
    fmi2Component c = init2();
    fmi2FMUstate s = NULL;
    expect("fmi2FreeFMUstate-NULL", F(fmi2FreeFMUstate)(c, NULL), ERR);
    expect("fmi2FreeFMUstate-*NULL", F(fmi2FreeFMUstate)(c, &s), OK);
}
static void p2_freestate_twice(void) {
    fmi2Component c = init2();
    fmi2FMUstate s = NULL;
    need("fmi2GetFMUstate", F(fmi2GetFMUstate)(c, &s) == fmi2OK);
    fmi2FMUstate copy = s;
    expect("fmi2FreeFMUstate", F(fmi2FreeFMUstate)(c, &s), OK);
    report("fmi2FreeFMUstate-sets-NULL", s == NULL, 1);
    expect("fmi2FreeFMUstate-again", F(fmi2FreeFMUstate)(c, &copy), ERR);
    expect("fmi2SetFMUstate-freed", F(fmi2SetFMUstate)(c, copy), ERR);
}
static void p2_state_other_instance(void) {
    fmi2Component a = init2(), b = init2();
    fmi2FMUstate s = NULL;
    need("fmi2GetFMUstate", F(fmi2GetFMUstate)(a, &s) == fmi2OK);
    F(fmi2FreeInstance)(a); /* its states go with it */
    expect("fmi2SetFMUstate-of-freed-instance", F(fmi2SetFMUstate)(b, s), ERR);
}
static void p2_size_null(void) {
    fmi2Component c = init2();
    fmi2FMUstate s = NULL;
    need("fmi2GetFMUstate", F(fmi2GetFMUstate)(c, &s) == fmi2OK);
    expect("fmi2SerializedFMUstateSize", F(fmi2SerializedFMUstateSize)(c, s, NULL), ERR);
}
static void p2_serialize_small(void) {
    fmi2Component c = init2();
    fmi2FMUstate s = NULL;
    size_t n = 0;
    need("fmi2GetFMUstate", F(fmi2GetFMUstate)(c, &s) == fmi2OK);
    need("fmi2SerializedFMUstateSize", F(fmi2SerializedFMUstateSize)(c, s, &n) == fmi2OK && n > 8);
    char *buffer = calloc(1, n);
    expect("fmi2SerializeFMUstate-too-small", F(fmi2SerializeFMUstate)(c, s, buffer, n / 2), ERR);
    expect("fmi2SerializeFMUstate-NULL", F(fmi2SerializeFMUstate)(c, s, NULL, n), ERR);
    expect("fmi2SerializeFMUstate-bogus-state", F(fmi2SerializeFMUstate)(c, (fmi2FMUstate)garbage, buffer, n), ERR);
}
static void p2_deserialize_garbage(void) {
    fmi2Component c = init2();
    char junk[256];
    memset(junk, 'x', sizeof junk);
    fmi2FMUstate s = NULL;
    expect("fmi2DeSerializeFMUstate", F(fmi2DeSerializeFMUstate)(c, junk, sizeof junk, &s), ERR);
    report("fmi2DeSerializeFMUstate-no-state", s == NULL, 1);
}
static void p2_deserialize_damaged(void) {
    fmi2Component c = init2();
    fmi2Byte *blob;
    size_t n = blob2(c, &blob);
    fmi2FMUstate s = NULL;
    expect("fmi2DeSerializeFMUstate-truncated", F(fmi2DeSerializeFMUstate)(c, blob, n - 1, &s), ERR);
    blob[n / 2] ^= 0x20;
    expect("fmi2DeSerializeFMUstate-flipped", F(fmi2DeSerializeFMUstate)(c, blob, n, &s), ERR);
    blob[n / 2] ^= 0x20;
    expect("fmi2DeSerializeFMUstate-NULL-out", F(fmi2DeSerializeFMUstate)(c, blob, n, NULL), ERR);
    expect("fmi2DeSerializeFMUstate-NULL-bytes", F(fmi2DeSerializeFMUstate)(c, NULL, n, &s), ERR);
    expect("fmi2DeSerializeFMUstate-intact", F(fmi2DeSerializeFMUstate)(c, blob, n, &s), OK);
    expect("fmi2SetFMUstate-intact", F(fmi2SetFMUstate)(c, s), OK);
}
static void p2_roundtrip(void) {
    /* what a correct host does still works: step, save, step, restore, step again = same */
    fmi2Component c = init2();
    double a, b;
    expect("fmi2DoStep", F(fmi2DoStep)(c, 0.0, 0.5, fmi2False), OK);
    fmi2Byte *blob;
    size_t n = blob2(c, &blob);
    expect("fmi2DoStep-2", F(fmi2DoStep)(c, 0.5, 0.5, fmi2False), OK);
    F(fmi2GetReal)(c, &vr_out, 1, &a);
    fmi2FMUstate s = NULL;
    expect("fmi2DeSerializeFMUstate", F(fmi2DeSerializeFMUstate)(c, blob, n, &s), OK);
    expect("fmi2SetFMUstate", F(fmi2SetFMUstate)(c, s), OK);
    expect("fmi2DoStep-again", F(fmi2DoStep)(c, 0.5, 0.5, fmi2False), OK);
    F(fmi2GetReal)(c, &vr_out, 1, &b);
    report("same-output", a == b, 1);
    expect("fmi2FreeFMUstate", F(fmi2FreeFMUstate)(c, &s), OK);
    expect("fmi2Terminate", F(fmi2Terminate)(c), OK);
    expect("fmi2Reset", F(fmi2Reset)(c), OK);
    expect("fmi2SetupExperiment", F(fmi2SetupExperiment)(c, fmi2False, 0, 0.0, fmi2False, 0), OK);
    F(fmi2FreeInstance)(c);
}
static void p2_getreal_null(void) {
    fmi2Component c = init2();
    double v;
    expect("fmi2GetReal-NULL-values", F(fmi2GetReal)(c, &vr_out, 1, NULL), ERR);
    expect("fmi2GetReal-NULL-refs", F(fmi2GetReal)(c, NULL, 1, &v), ERR);
    expect("fmi2GetReal-none", F(fmi2GetReal)(c, NULL, 0, NULL), OK);
}
static void p2_setstring_null(void) {
    fmi2Component c = inst2();
    fmi2String values[] = {NULL};
    expect("fmi2SetString-NULL-string", F(fmi2SetString)(c, &vr_string, 1, values), ERR);
}
static void p2_status_null(void) {
    fmi2Component c = init2();
    expect("fmi2GetRealStatus-NULL", F(fmi2GetRealStatus)(c, fmi2LastSuccessfulTime, NULL), ERR);
    expect("fmi2GetBooleanStatus-NULL", F(fmi2GetBooleanStatus)(c, fmi2Terminated, NULL), ERR);
    expect("fmi2GetStatus-NULL", F(fmi2GetStatus)(c, fmi2DoStepStatus, NULL), ERR);
}

/* FMI 2.0: instances after free */
static void f2_free_twice(void) {
    fmi2Component c = init2();
    F(fmi2FreeInstance)(c);
    F(fmi2FreeInstance)(c);
    report("fmi2FreeInstance-twice-survived", 1, 1);
}
static void f2_use_after_free(void) {
    fmi2Component c = init2();
    double v;
    F(fmi2FreeInstance)(c);
    expect_silent("fmi2DoStep", F(fmi2DoStep)(c, 0.0, 0.1, fmi2True), ERR);
    expect_silent("fmi2GetReal", F(fmi2GetReal)(c, &vr_out, 1, &v), ERR);
    expect_silent("fmi2Terminate", F(fmi2Terminate)(c), ERR);
    expect_silent("fmi2Reset", F(fmi2Reset)(c), ERR);
}
static void f2_free_then_new(void) {
    /* a stale handle must not reach the next instance */
    fmi2Component old = init2();
    F(fmi2FreeInstance)(old);
    fmi2Component c = init2();
    report("new-handle-differs", c != old, 1);
    expect_silent("fmi2Terminate-stale", F(fmi2Terminate)(old), ERR);
    expect("fmi2DoStep-new", F(fmi2DoStep)(c, 0.0, 0.1, fmi2True), OK);
}

/* FMI 2.0: the state machine */
static void s2_terminate_instantiated(void) { expect("fmi2Terminate", F(fmi2Terminate)(inst2()), ERR); }
static void s2_terminate_initmode(void) {
    fmi2Component c = inst2();
    need("fmi2EnterInitializationMode", F(fmi2EnterInitializationMode)(c) == fmi2OK);
    expect("fmi2Terminate", F(fmi2Terminate)(c), ERR);
}
static void s2_terminate_twice(void) {
    fmi2Component c = init2();
    expect("fmi2Terminate", F(fmi2Terminate)(c), OK);
    expect("fmi2Terminate-again", F(fmi2Terminate)(c), ERR);
}
static void s2_after_fatal(void) {
    fmi2Component c = fatal2();
    fmi2FMUstate s = NULL;
    double v;
    expect("fmi2Terminate", F(fmi2Terminate)(c), ERR);
    expect("fmi2GetFMUstate", F(fmi2GetFMUstate)(c, &s), ERR);
    expect("fmi2EnterInitializationMode", F(fmi2EnterInitializationMode)(c), ERR);
    expect("fmi2GetReal", F(fmi2GetReal)(c, &vr_out, 1, &v), ERR);
    expect("fmi2Reset", F(fmi2Reset)(c), ERR);
    F(fmi2FreeInstance)(c);
}
static void s2_fatal_logged(void) {
    /* the FMU's own reason reaches the logger although loggingOn = false */
    fmi2Component c = inst2();
    double bad = -1.0;
    expect("fmi2SetReal", F(fmi2SetReal)(c, &vr_param, 1, &bad), FATAL);
}
static void s2_step_instantiated(void) { expect("fmi2DoStep", F(fmi2DoStep)(inst2(), 0.0, 0.1, fmi2True), ERR); }
static void s2_step_initmode(void) {
    fmi2Component c = inst2();
    need("fmi2EnterInitializationMode", F(fmi2EnterInitializationMode)(c) == fmi2OK);
    expect("fmi2DoStep", F(fmi2DoStep)(c, 0.0, 0.1, fmi2True), ERR);
}
static void s2_step_terminated(void) {
    fmi2Component c = init2();
    need("fmi2Terminate", F(fmi2Terminate)(c) == fmi2OK);
    expect("fmi2DoStep", F(fmi2DoStep)(c, 0.0, 0.1, fmi2True), ERR);
}
static void s2_step_not_at_start(void) {
    fmi2Component c = init2();
    expect("fmi2DoStep", F(fmi2DoStep)(c, 5.0, 0.1, fmi2True), REFUSED_STEP_2);
    expect("fmi2DoStep-at-start", F(fmi2DoStep)(c, 0.0, 0.1, fmi2True), OK);
}
static void s2_init_twice(void) {
    fmi2Component c = inst2();
    need("fmi2EnterInitializationMode", F(fmi2EnterInitializationMode)(c) == fmi2OK);
    expect("fmi2EnterInitializationMode-again", F(fmi2EnterInitializationMode)(c), ERR);
    expect("fmi2SetupExperiment-late", F(fmi2SetupExperiment)(c, fmi2False, 0, 0.0, fmi2False, 0), ERR);
}
static void s2_exit_instantiated(void) { expect("fmi2ExitInitializationMode", F(fmi2ExitInitializationMode)(inst2()), ERR); }
static void s2_setreal_terminated(void) {
    fmi2Component c = init2();
    double v = 1000.0;
    need("fmi2Terminate", F(fmi2Terminate)(c) == fmi2OK);
    expect("fmi2SetReal", F(fmi2SetReal)(c, &vr_param, 1, &v), ERR);
    expect("fmi2GetReal", F(fmi2GetReal)(c, &vr_out, 1, &v), OK);
}
static void s2_get_instantiated(void) {
    /* FMI 2.0 has values to get from Initialization Mode on */
    double v;
    expect("fmi2GetReal", F(fmi2GetReal)(inst2(), &vr_out, 1, &v), ERR);
}
static void s2_status_instantiated(void) {
    fmi2Boolean b;
    expect("fmi2GetBooleanStatus", F(fmi2GetBooleanStatus)(inst2(), fmi2Terminated, &b), ERR);
}
static void s2_model_exchange_calls(void) {
    fmi2Component c = init2();
    fmi2EventInfo info;
    fmi2Boolean a, b;
    double x[16];
    expect("fmi2EnterEventMode", F(fmi2EnterEventMode)(c), ERR);
    expect("fmi2NewDiscreteStates", F(fmi2NewDiscreteStates)(c, &info), ERR);
    expect("fmi2EnterContinuousTimeMode", F(fmi2EnterContinuousTimeMode)(c), ERR);
    expect("fmi2CompletedIntegratorStep", F(fmi2CompletedIntegratorStep)(c, fmi2True, &a, &b), ERR);
    expect("fmi2SetTime", F(fmi2SetTime)(c, 1.0), ERR);
    expect("fmi2SetContinuousStates", F(fmi2SetContinuousStates)(c, x, 10), ERR);
    expect("fmi2GetDerivatives", F(fmi2GetDerivatives)(c, x, 10), ERR);
    expect("fmi2GetEventIndicators", F(fmi2GetEventIndicators)(c, x, 0), ERR);
    expect("fmi2GetContinuousStates", F(fmi2GetContinuousStates)(c, x, 10), ERR);
    expect("fmi2GetNominalsOfContinuousStates", F(fmi2GetNominalsOfContinuousStates)(c, x, 10), ERR);
    expect("fmi2DoStep-still", F(fmi2DoStep)(c, 0.0, 0.1, fmi2True), OK);
}
static void s2_unsupported(void) {
    fmi2Component c = init2();
    double x[2] = {0, 0};
    fmi2Integer order = 1;
    expect("fmi2GetDirectionalDerivative", F(fmi2GetDirectionalDerivative)(c, &vr_out, 1, &vr_param, 1, x, x), ERR);
    expect("fmi2SetRealInputDerivatives", F(fmi2SetRealInputDerivatives)(c, &vr_param, 1, &order, x), ERR);
    expect("fmi2GetRealOutputDerivatives", F(fmi2GetRealOutputDerivatives)(c, &vr_out, 1, &order, x), ERR);
    expect("fmi2CancelStep", F(fmi2CancelStep)(c), ERR);
    expect("fmi2DoStep-still", F(fmi2DoStep)(c, 0.0, 0.1, fmi2True), OK);
}

/* FMI 3.0: calls on a NULL instance */
static void n3_step(void) {
    fmi3Boolean a, b, c;
    fmi3Float64 t;
    expect_silent("fmi3DoStep", F(fmi3DoStep)(NULL, 0.0, 0.1, fmi3True, &a, &b, &c, &t), ERR);
}
static void n3_enter(void) {
    expect_silent("fmi3EnterInitializationMode", F(fmi3EnterInitializationMode)(NULL, 0, 0, 0, 0, 0), ERR);
}
static void n3_exit(void) { expect_silent("fmi3ExitInitializationMode", F(fmi3ExitInitializationMode)(NULL), ERR); }
static void n3_terminate(void) { expect_silent("fmi3Terminate", F(fmi3Terminate)(NULL), ERR); }
static void n3_reset(void) { expect_silent("fmi3Reset", F(fmi3Reset)(NULL), ERR); }
static void n3_free(void) { F(fmi3FreeInstance)(NULL); report("fmi3FreeInstance-survived", 1, 1); }
static void n3_get(void) {
    double v;
    expect_silent("fmi3GetFloat64", F(fmi3GetFloat64)(NULL, &vr_out, 1, &v, 1), ERR);
}
static void n3_derivatives(void) {
    double x[16];
    expect_silent("fmi3GetContinuousStateDerivatives", F(fmi3GetContinuousStateDerivatives)(NULL, x, 10), ERR);
}
static void n3_getstate(void) {
    fmi3FMUState s = NULL;
    expect_silent("fmi3GetFMUState", F(fmi3GetFMUState)(NULL, &s), ERR);
}
static void n3_debug(void) { expect_silent("fmi3SetDebugLogging", F(fmi3SetDebugLogging)(NULL, fmi3True, 0, NULL), ERR); }
static void n3_number(void) {
    size_t n;
    expect_silent("fmi3GetNumberOfContinuousStates", F(fmi3GetNumberOfContinuousStates)(NULL, &n), ERR);
}
static void n3_update(void) {
    fmi3Boolean a, b, c, d, e;
    fmi3Float64 t;
    expect_silent("fmi3UpdateDiscreteStates", F(fmi3UpdateDiscreteStates)(NULL, &a, &b, &c, &d, &e, &t), ERR);
}
static void g3_garbage_instance(void) {
    expect_silent("fmi3Terminate", F(fmi3Terminate)((fmi3Instance)garbage), ERR);
    F(fmi3FreeInstance)((fmi3Instance)garbage);
    report("fmi3FreeInstance-survived", 1, 1);
}

/* FMI 3.0: instantiate */
static void i3_null_name(void) {
    expect_pointer("fmi3InstantiateCoSimulation",
                   F(fmi3InstantiateCoSimulation)(NULL, token, resources, fmi3False, fmi3False, fmi3False, fmi3False,
                                                  NULL, 0, NULL, log3, NULL), IS_NULL);
    expect_pointer("fmi3InstantiateModelExchange",
                   F(fmi3InstantiateModelExchange)(NULL, token, resources, fmi3False, fmi3False, NULL, log3), IS_NULL);
}
static void i3_null_token(void) {
    expect_pointer("fmi3InstantiateCoSimulation",
                   F(fmi3InstantiateCoSimulation)("hostile", NULL, resources, fmi3False, fmi3False, fmi3False,
                                                  fmi3False, NULL, 0, NULL, log3, NULL), IS_NULL);
}
static void i3_null_log(void) {
    fmi3Instance i = F(fmi3InstantiateCoSimulation)("hostile", token, resources, fmi3False, fmi3True, fmi3False,
                                                    fmi3False, NULL, 0, NULL, NULL, NULL);
    need("fmi3InstantiateCoSimulation", i != NULL);
    expect_silent("fmi3DoStep-instantiated", step3(i, 0.0, 0.1), ERR);
    double bad = -1.0;
    expect_silent("fmi3SetFloat64-refused", F(fmi3SetFloat64)(i, &vr_param, 1, &bad, 1), FATAL);
    F(fmi3FreeInstance)(i);
    fmi3Instance m = F(fmi3InstantiateModelExchange)("hostile", token, resources, fmi3False, fmi3True, NULL, NULL);
    need("fmi3InstantiateModelExchange", m != NULL);
    double x[16];
    expect_silent("fmi3GetContinuousStateDerivatives", F(fmi3GetContinuousStateDerivatives)(m, x, 10), ERR);
}
static void i3_scheduled(void) {
    expect_pointer("fmi3InstantiateScheduledExecution",
                   F(fmi3InstantiateScheduledExecution)("hostile", token, resources, fmi3False, fmi3False, NULL, log3,
                                                        NULL, NULL, NULL), IS_NULL);
}
static void i3_event_mode(void) {
    /* hasEventMode = false in the modelDescription */
    expect_pointer("fmi3InstantiateCoSimulation",
                   F(fmi3InstantiateCoSimulation)("hostile", token, resources, fmi3False, fmi3False, fmi3True,
                                                  fmi3False, NULL, 0, NULL, log3, NULL), IS_NULL);
}

/* FMI 3.0: pointers */
static void p3_step_null_outputs(void) {
    fmi3Instance i = cs3();
    init3(i);
    fmi3Boolean a, b, c;
    fmi3Float64 t;
    expect("fmi3DoStep-NULL-event", F(fmi3DoStep)(i, 0.0, 0.1, fmi3True, NULL, &b, &c, &t), ERR);
    expect("fmi3DoStep-NULL-terminate", F(fmi3DoStep)(i, 0.0, 0.1, fmi3True, &a, NULL, &c, &t), ERR);
    expect("fmi3DoStep-NULL-early", F(fmi3DoStep)(i, 0.0, 0.1, fmi3True, &a, &b, NULL, &t), ERR);
    expect("fmi3DoStep-NULL-time", F(fmi3DoStep)(i, 0.0, 0.1, fmi3True, &a, &b, &c, NULL), ERR);
    expect("fmi3DoStep-all-NULL", F(fmi3DoStep)(i, 0.0, 0.1, fmi3True, NULL, NULL, NULL, NULL), ERR);
    expect("fmi3DoStep-after", step3(i, 0.0, 0.1), OK);
}
static void p3_debug_null_categories(void) {
    fmi3Instance i = cs3();
    expect("fmi3SetDebugLogging", F(fmi3SetDebugLogging)(i, fmi3True, 2, NULL), ERR);
    fmi3String categories[] = {"logStatusError", NULL};
    expect("fmi3SetDebugLogging-NULL-entry", F(fmi3SetDebugLogging)(i, fmi3True, 2, categories), ERR);
    expect("fmi3SetDebugLogging-ok", F(fmi3SetDebugLogging)(i, fmi3True, 1, categories), OK);
}
static void p3_number_null(void) {
    fmi3Instance i = me3();
    expect("fmi3GetNumberOfContinuousStates", F(fmi3GetNumberOfContinuousStates)(i, NULL), ERR);
    expect("fmi3GetNumberOfEventIndicators", F(fmi3GetNumberOfEventIndicators)(i, NULL), ERR);
    size_t n = 99;
    expect("fmi3GetNumberOfEventIndicators-ok", F(fmi3GetNumberOfEventIndicators)(i, &n), OK);
    report("no-event-indicators", n == 0, 1);
}
static void p3_getstate_null(void) {
    fmi3Instance i = cs3();
    init3(i);
    expect("fmi3GetFMUState", F(fmi3GetFMUState)(i, NULL), ERR);
    fmi3FMUState s = (fmi3FMUState)garbage;
    expect("fmi3GetFMUState-bogus-reuse", F(fmi3GetFMUState)(i, &s), ERR);
}
static void p3_setstate_bogus(void) {
    fmi3Instance i = cs3();
    init3(i);
    expect("fmi3SetFMUState-NULL", F(fmi3SetFMUState)(i, NULL), ERR);
    expect("fmi3SetFMUState-bogus", F(fmi3SetFMUState)(i, (fmi3FMUState)garbage), ERR);
    expect("fmi3DoStep-after", step3(i, 0.0, 0.1), OK);
}
static void p3_freestate_twice(void) {
    fmi3Instance i = cs3();
    init3(i);
    fmi3FMUState s = NULL;
    need("fmi3GetFMUState", F(fmi3GetFMUState)(i, &s) == fmi3OK);
    fmi3FMUState copy = s;
    expect("fmi3FreeFMUState-NULL", F(fmi3FreeFMUState)(i, NULL), ERR);
    expect("fmi3FreeFMUState", F(fmi3FreeFMUState)(i, &s), OK);
    report("fmi3FreeFMUState-sets-NULL", s == NULL, 1);
    expect("fmi3FreeFMUState-*NULL", F(fmi3FreeFMUState)(i, &s), OK);
    expect("fmi3FreeFMUState-again", F(fmi3FreeFMUState)(i, &copy), ERR);
    expect("fmi3SetFMUState-freed", F(fmi3SetFMUState)(i, copy), ERR);
}
static void p3_serialize_bad(void) {
    fmi3Instance i = cs3();
    init3(i);
    fmi3FMUState s = NULL;
    size_t n = 0;
    need("fmi3GetFMUState", F(fmi3GetFMUState)(i, &s) == fmi3OK);
    expect("fmi3SerializedFMUStateSize-NULL", F(fmi3SerializedFMUStateSize)(i, s, NULL), ERR);
    expect("fmi3SerializedFMUStateSize-bogus", F(fmi3SerializedFMUStateSize)(i, (fmi3FMUState)garbage, &n), ERR);
    need("fmi3SerializedFMUStateSize", F(fmi3SerializedFMUStateSize)(i, s, &n) == fmi3OK && n > 8);
    fmi3Byte *buffer = calloc(1, n);
    expect("fmi3SerializeFMUState-too-small", F(fmi3SerializeFMUState)(i, s, buffer, n / 2), ERR);
    expect("fmi3SerializeFMUState-NULL", F(fmi3SerializeFMUState)(i, s, NULL, n), ERR);
}
static void p3_deserialize_bad(void) {
    fmi3Instance i = cs3();
    init3(i);
    char junk[256];
    memset(junk, 'x', sizeof junk);
    fmi3FMUState s = NULL;
    expect("fmi3DeserializeFMUState-garbage", F(fmi3DeserializeFMUState)(i, (fmi3Byte *)junk, sizeof junk, &s), ERR);
    fmi3Byte *blob;
    size_t n = blob3(i, &blob);
    expect("fmi3DeserializeFMUState-truncated", F(fmi3DeserializeFMUState)(i, blob, n - 1, &s), ERR);
    blob[n / 2] ^= 0x20;
    expect("fmi3DeserializeFMUState-flipped", F(fmi3DeserializeFMUState)(i, blob, n, &s), ERR);
    blob[n / 2] ^= 0x20;
    expect("fmi3DeserializeFMUState-NULL-out", F(fmi3DeserializeFMUState)(i, blob, n, NULL), ERR);
    expect("fmi3DeserializeFMUState-intact", F(fmi3DeserializeFMUState)(i, blob, n, &s), OK);
    expect("fmi3SetFMUState-intact", F(fmi3SetFMUState)(i, s), OK);
}
static void p3_roundtrip(void) {
    fmi3Instance i = cs3();
    init3(i);
    double a, b;
    expect("fmi3DoStep", step3(i, 0.0, 0.5), OK);
    fmi3Byte *blob;
    size_t n = blob3(i, &blob);
    expect("fmi3DoStep-2", step3(i, 0.5, 0.5), OK);
    F(fmi3GetFloat64)(i, &vr_out, 1, &a, 1);
    fmi3FMUState s = NULL;
    expect("fmi3DeserializeFMUState", F(fmi3DeserializeFMUState)(i, blob, n, &s), OK);
    expect("fmi3SetFMUState", F(fmi3SetFMUState)(i, s), OK);
    expect("fmi3DoStep-again", step3(i, 0.5, 0.5), OK);
    F(fmi3GetFloat64)(i, &vr_out, 1, &b, 1);
    report("same-output", a == b, 1);
    expect("fmi3Terminate", F(fmi3Terminate)(i), OK);
    expect("fmi3Reset", F(fmi3Reset)(i), OK);
    init3(i);
    expect("fmi3DoStep-after-reset", step3(i, 0.0, 0.5), OK);
    F(fmi3FreeInstance)(i);
}
static void p3_values_null(void) {
    fmi3Instance i = cs3();
    double v[2];
    expect("fmi3GetFloat64-NULL-values", F(fmi3GetFloat64)(i, &vr_out, 1, NULL, 1), ERR);
    expect("fmi3GetFloat64-wrong-count", F(fmi3GetFloat64)(i, &vr_out, 1, v, 2), ERR);
    fmi3String values[] = {NULL};
    expect("fmi3SetString-NULL-string", F(fmi3SetString)(i, &vr_string, 1, values, 1), ERR);
}

/* FMI 3.0: Model Exchange */
static void m3_derivatives_instantiated(void) {
    double x[64];
    expect("fmi3GetContinuousStateDerivatives", F(fmi3GetContinuousStateDerivatives)(me3(), x, 10), ERR);
}
static void m3_states_instantiated(void) {
    fmi3Instance i = me3();
    double x[64];
    size_t n = states3(i);
    expect("fmi3GetContinuousStates", F(fmi3GetContinuousStates)(i, x, n), ERR);
    expect("fmi3SetContinuousStates", F(fmi3SetContinuousStates)(i, x, n), ERR);
    expect("fmi3GetEventIndicators", F(fmi3GetEventIndicators)(i, x, 0), ERR);
}
static void m3_derivatives_initmode(void) {
    fmi3Instance i = me3();
    double x[64];
    size_t n = states3(i);
    need("fmi3EnterInitializationMode", F(fmi3EnterInitializationMode)(i, 0, 0, 0.0, 0, 0) == fmi3OK);
    /* FMI allows it; this FMU has no derivatives before its parameters are fixed: Error, not Fatal */
    expect("fmi3GetContinuousStateDerivatives", F(fmi3GetContinuousStateDerivatives)(i, x, n), ERR);
    expect("fmi3ExitInitializationMode-after", F(fmi3ExitInitializationMode)(i), OK);
}
static void m3_wrong_counts(void) {
    fmi3Instance i = ct3();
    double x[64];
    size_t n = states3(i);
    expect("fmi3GetContinuousStates-ok", F(fmi3GetContinuousStates)(i, x, n), OK);
    expect("fmi3GetContinuousStates-n+1", F(fmi3GetContinuousStates)(i, x, n + 1), ERR);
    expect("fmi3GetContinuousStates-n-1", F(fmi3GetContinuousStates)(i, x, n - 1), ERR);
    expect("fmi3GetContinuousStateDerivatives-n+1", F(fmi3GetContinuousStateDerivatives)(i, x, n + 1), ERR);
    expect("fmi3GetNominalsOfContinuousStates-n+1", F(fmi3GetNominalsOfContinuousStates)(i, x, n + 1), ERR);
    expect("fmi3GetEventIndicators-1", F(fmi3GetEventIndicators)(i, x, 1), ERR);
    expect("fmi3SetContinuousStates-n-1", F(fmi3SetContinuousStates)(i, x, n - 1), ERR);
    expect("fmi3GetContinuousStates-NULL", F(fmi3GetContinuousStates)(i, NULL, n), ERR);
    expect("fmi3GetContinuousStateDerivatives-NULL", F(fmi3GetContinuousStateDerivatives)(i, NULL, n), ERR);
    expect("fmi3SetContinuousStates-NULL", F(fmi3SetContinuousStates)(i, NULL, n), ERR);
    expect("fmi3GetContinuousStateDerivatives-ok", F(fmi3GetContinuousStateDerivatives)(i, x, n), OK);
}
static void m3_completed_instantiated(void) {
    fmi3Boolean a, b;
    expect("fmi3CompletedIntegratorStep", F(fmi3CompletedIntegratorStep)(me3(), fmi3True, &a, &b), ERR);
}
static void m3_completed_null(void) {
    fmi3Instance i = ct3();
    fmi3Boolean a, b;
    expect("fmi3CompletedIntegratorStep-NULL", F(fmi3CompletedIntegratorStep)(i, fmi3True, NULL, NULL), ERR);
    expect("fmi3CompletedIntegratorStep-ok", F(fmi3CompletedIntegratorStep)(i, fmi3True, &a, &b), OK);
}
static void m3_update_null(void) {
    fmi3Instance i = me3();
    init3(i);
    expect("fmi3UpdateDiscreteStates-NULL", F(fmi3UpdateDiscreteStates)(i, NULL, NULL, NULL, NULL, NULL, NULL), ERR);
}
static void m3_mode_errors(void) {
    fmi3Instance i = me3();
    fmi3Boolean a, b, c, d, e;
    fmi3Float64 t;
    expect("fmi3EnterContinuousTimeMode-instantiated", F(fmi3EnterContinuousTimeMode)(i), ERR);
    expect("fmi3UpdateDiscreteStates-instantiated", F(fmi3UpdateDiscreteStates)(i, &a, &b, &c, &d, &e, &t), ERR);
    expect("fmi3SetTime-instantiated", F(fmi3SetTime)(i, 1.0), ERR);
    expect("fmi3EnterEventMode-instantiated", F(fmi3EnterEventMode)(i), ERR);
    init3(i);
    expect("fmi3DoStep-on-ME", step3(i, 0.0, 0.1), ERR);
    expect("fmi3EnterStepMode-on-ME", F(fmi3EnterStepMode)(i), ERR);
    expect("fmi3CompletedIntegratorStep-event-mode", F(fmi3CompletedIntegratorStep)(i, fmi3True, &a, &b), ERR);
    expect("fmi3EnterContinuousTimeMode", F(fmi3EnterContinuousTimeMode)(i), OK);
    expect("fmi3UpdateDiscreteStates-continuous-time", F(fmi3UpdateDiscreteStates)(i, &a, &b, &c, &d, &e, &t), ERR);
    expect("fmi3EnterEventMode", F(fmi3EnterEventMode)(i), OK);
    expect("fmi3UpdateDiscreteStates", F(fmi3UpdateDiscreteStates)(i, &a, &b, &c, &d, &e, &t), OK);
}
static void m3_cs_calls_me(void) {
    fmi3Instance i = cs3();
    init3(i);
    double x[64];
    fmi3Boolean a, b;
    expect("fmi3GetContinuousStateDerivatives-on-CS", F(fmi3GetContinuousStateDerivatives)(i, x, 10), ERR);
    expect("fmi3CompletedIntegratorStep-on-CS", F(fmi3CompletedIntegratorStep)(i, fmi3True, &a, &b), ERR);
    expect("fmi3SetTime-on-CS", F(fmi3SetTime)(i, 0.5), ERR);
    expect("fmi3EnterEventMode-on-CS", F(fmi3EnterEventMode)(i), ERR);
    expect("fmi3EnterContinuousTimeMode-on-CS", F(fmi3EnterContinuousTimeMode)(i), ERR);
    expect("fmi3DoStep-still", step3(i, 0.0, 0.1), OK);
}

/* FMI 3.0: instances after free */
static void f3_free_twice(void) {
    fmi3Instance i = cs3();
    init3(i);
    F(fmi3FreeInstance)(i);
    F(fmi3FreeInstance)(i);
    report("fmi3FreeInstance-twice-survived", 1, 1);
}
static void f3_use_after_free(void) {
    fmi3Instance i = cs3();
    init3(i);
    double v;
    F(fmi3FreeInstance)(i);
    expect_silent("fmi3DoStep", step3(i, 0.0, 0.1), ERR);
    expect_silent("fmi3GetFloat64", F(fmi3GetFloat64)(i, &vr_out, 1, &v, 1), ERR);
    expect_silent("fmi3Terminate", F(fmi3Terminate)(i), ERR);
    double x[16];
    expect_silent("fmi3GetContinuousStateDerivatives", F(fmi3GetContinuousStateDerivatives)(i, x, 10), ERR);
}
static void f3_free_then_new(void) {
    fmi3Instance old = cs3();
    F(fmi3FreeInstance)(old);
    fmi3Instance i = cs3();
    init3(i);
    report("new-handle-differs", i != old, 1);
    expect_silent("fmi3Terminate-stale", F(fmi3Terminate)(old), ERR);
    expect("fmi3DoStep-new", step3(i, 0.0, 0.1), OK);
}

/* FMI 3.0: the state machine */
static void s3_terminate_instantiated(void) { expect("fmi3Terminate", F(fmi3Terminate)(cs3()), ERR); }
static void s3_terminate_twice(void) {
    fmi3Instance i = cs3();
    init3(i);
    expect("fmi3Terminate", F(fmi3Terminate)(i), OK);
    expect("fmi3Terminate-again", F(fmi3Terminate)(i), ERR);
}
static void s3_after_fatal(void) {
    fmi3Instance i = fatal3();
    fmi3FMUState s = NULL;
    double v;
    expect("fmi3Terminate", F(fmi3Terminate)(i), ERR);
    expect("fmi3GetFMUState", F(fmi3GetFMUState)(i, &s), ERR);
    expect("fmi3EnterInitializationMode", F(fmi3EnterInitializationMode)(i, 0, 0, 0, 0, 0), ERR);
    expect("fmi3GetFloat64", F(fmi3GetFloat64)(i, &vr_out, 1, &v, 1), ERR);
    expect("fmi3Reset", F(fmi3Reset)(i), ERR);
    F(fmi3FreeInstance)(i);
}
static void s3_fatal_logged(void) {
    fmi3Instance i = cs3();
    double bad = -1.0;
    expect("fmi3SetFloat64", F(fmi3SetFloat64)(i, &vr_param, 1, &bad, 1), FATAL);
}
static void s3_step_instantiated(void) { expect("fmi3DoStep", step3(cs3(), 0.0, 0.1), ERR); }
static void s3_step_terminated(void) {
    fmi3Instance i = cs3();
    init3(i);
    need("fmi3Terminate", F(fmi3Terminate)(i) == fmi3OK);
    expect("fmi3DoStep", step3(i, 0.0, 0.1), ERR);
}
static void s3_step_not_at_start(void) {
    fmi3Instance i = cs3();
    need("fmi3EnterInitializationMode", F(fmi3EnterInitializationMode)(i, 0, 0, 1.0, 0, 0) == fmi3OK);
    need("fmi3ExitInitializationMode", F(fmi3ExitInitializationMode)(i) == fmi3OK);
    expect("fmi3DoStep-before-start", step3(i, 0.0, 0.1), ERR);
    expect("fmi3DoStep-after-start", step3(i, 5.0, 0.1), ERR);
    expect("fmi3DoStep-at-start", step3(i, 1.0, 0.1), OK);
}
static void s3_init_twice(void) {
    fmi3Instance i = cs3();
    need("fmi3EnterInitializationMode", F(fmi3EnterInitializationMode)(i, 0, 0, 0, 0, 0) == fmi3OK);
    expect("fmi3EnterInitializationMode-again", F(fmi3EnterInitializationMode)(i, 0, 0, 0, 0, 0), ERR);
    expect("fmi3EnterStepMode-initialization", F(fmi3EnterStepMode)(i), ERR);
}
static void s3_exit_instantiated(void) { expect("fmi3ExitInitializationMode", F(fmi3ExitInitializationMode)(cs3()), ERR); }
static void s3_get_instantiated(void) {
    /* FMI 3.0 has start values to get before initialization */
    double v = -1.0;
    expect("fmi3GetFloat64", F(fmi3GetFloat64)(cs3(), &vr_param, 1, &v, 1), OK);
    report("fmi3GetFloat64-start-value", v > 0.0, 1);
}
static void s3_configuration(void) {
    fmi3Instance i = cs3();
    expect("fmi3EnterConfigurationMode", F(fmi3EnterConfigurationMode)(i), ERR);
    expect("fmi3ExitConfigurationMode", F(fmi3ExitConfigurationMode)(i), ERR);
}
static void s3_setfloat_terminated(void) {
    fmi3Instance i = cs3();
    init3(i);
    double v = 1000.0;
    need("fmi3Terminate", F(fmi3Terminate)(i) == fmi3OK);
    expect("fmi3GetFloat64-terminated", F(fmi3GetFloat64)(i, &vr_out, 1, &v, 1), OK);
}
static void s3_unsupported(void) {
    fmi3Instance i = cs3();
    init3(i);
    unsigned int vr = vr_out;
    float f32 = 0;
    fmi3Int8 i8 = 0;
    fmi3UInt8 u8 = 0;
    fmi3Int16 i16 = 0;
    fmi3UInt16 u16 = 0;
    fmi3UInt32 u32 = 0;
    fmi3Clock clk = 0;
    size_t size = 0, nd = 0;
    fmi3Binary bin = NULL;
    double d = 0;
    fmi3UInt64 u64 = 0;
    fmi3IntervalQualifier q;
    fmi3Int32 order = 1;
    expect("fmi3GetFloat32", F(fmi3GetFloat32)(i, &vr, 1, &f32, 1), ERR);
    expect("fmi3SetFloat32", F(fmi3SetFloat32)(i, &vr, 1, &f32, 1), ERR);
    expect("fmi3GetInt8", F(fmi3GetInt8)(i, &vr, 1, &i8, 1), ERR);
    expect("fmi3SetInt8", F(fmi3SetInt8)(i, &vr, 1, &i8, 1), ERR);
    expect("fmi3GetUInt8", F(fmi3GetUInt8)(i, &vr, 1, &u8, 1), ERR);
    expect("fmi3GetInt16", F(fmi3GetInt16)(i, &vr, 1, &i16, 1), ERR);
    expect("fmi3GetUInt16", F(fmi3GetUInt16)(i, &vr, 1, &u16, 1), ERR);
    expect("fmi3GetUInt32", F(fmi3GetUInt32)(i, &vr, 1, &u32, 1), ERR);
    expect("fmi3SetUInt32", F(fmi3SetUInt32)(i, &vr, 1, &u32, 1), ERR);
    expect("fmi3GetFloat32-none", F(fmi3GetFloat32)(i, NULL, 0, NULL, 0), OK);
    expect("fmi3GetClock", F(fmi3GetClock)(i, &vr, 1, &clk), ERR);
    expect("fmi3SetClock", F(fmi3SetClock)(i, &vr, 1, &clk), ERR);
    expect("fmi3GetBinary", F(fmi3GetBinary)(i, &vr, 1, &size, &bin, 1), ERR);
    expect("fmi3SetBinary", F(fmi3SetBinary)(i, &vr, 1, &size, (const fmi3Binary *)&bin, 1), ERR);
    expect("fmi3GetIntervalDecimal", F(fmi3GetIntervalDecimal)(i, &vr, 1, &d, &q), ERR);
    expect("fmi3GetIntervalFraction", F(fmi3GetIntervalFraction)(i, &vr, 1, &u64, &u64, &q), ERR);
    expect("fmi3GetShiftDecimal", F(fmi3GetShiftDecimal)(i, &vr, 1, &d), ERR);
    expect("fmi3GetShiftFraction", F(fmi3GetShiftFraction)(i, &vr, 1, &u64, &u64), ERR);
    expect("fmi3SetIntervalDecimal", F(fmi3SetIntervalDecimal)(i, &vr, 1, &d), ERR);
    expect("fmi3SetIntervalFraction", F(fmi3SetIntervalFraction)(i, &vr, 1, &u64, &u64), ERR);
    expect("fmi3SetShiftDecimal", F(fmi3SetShiftDecimal)(i, &vr, 1, &d), ERR);
    expect("fmi3SetShiftFraction", F(fmi3SetShiftFraction)(i, &vr, 1, &u64, &u64), ERR);
    expect("fmi3EvaluateDiscreteStates", F(fmi3EvaluateDiscreteStates)(i), ERR);
    expect("fmi3ActivateModelPartition", F(fmi3ActivateModelPartition)(i, vr, 0.0), ERR);
    expect("fmi3GetNumberOfVariableDependencies", F(fmi3GetNumberOfVariableDependencies)(i, vr, &nd), ERR);
    expect("fmi3GetVariableDependencies", F(fmi3GetVariableDependencies)(i, vr, NULL, NULL, NULL, NULL, 0), ERR);
    expect("fmi3GetDirectionalDerivative", F(fmi3GetDirectionalDerivative)(i, &vr, 1, &vr_param, 1, &d, 1, &d, 1), ERR);
    expect("fmi3GetAdjointDerivative", F(fmi3GetAdjointDerivative)(i, &vr, 1, &vr_param, 1, &d, 1, &d, 1), ERR);
    expect("fmi3GetOutputDerivatives", F(fmi3GetOutputDerivatives)(i, &vr, 1, &order, &d, 1), ERR);
    expect("fmi3DoStep-still", step3(i, 0.0, 0.1), OK);
}

/* Threads: 8 at once, each its own instances and FMU states, created and freed 10 times (the
 * shim's registry is shared by all); a thread counts its calls that did not return OK. */
#define THREADS 8
static void *worker(void *arg) {
    int *failed = arg;
    for (int round = 0; round < 10; round++) {
        if (version == 2) {
            fmi2Component c = F(fmi2Instantiate)("thread", fmi2CoSimulation, token, resources, &callbacks2,
                                                 fmi2False, fmi2False);
            if (!c) { (*failed)++; continue; }
            fmi2FMUstate s = NULL;
            *failed += F(fmi2SetupExperiment)(c, fmi2False, 0, 0.0, fmi2False, 0) != fmi2OK;
            *failed += F(fmi2EnterInitializationMode)(c) != fmi2OK;
            *failed += F(fmi2ExitInitializationMode)(c) != fmi2OK;
            *failed += F(fmi2DoStep)(c, 0.0, 0.01, fmi2True) != fmi2OK;
            *failed += F(fmi2GetFMUstate)(c, &s) != fmi2OK;
            *failed += F(fmi2SetFMUstate)(c, s) != fmi2OK;
            if (round % 2) *failed += F(fmi2FreeFMUstate)(c, &s) != fmi2OK; /* else freed with c */
            F(fmi2FreeInstance)(c);
            *failed += F(fmi2DoStep)(c, 0.01, 0.01, fmi2True) != fmi2Error; /* freed */
        } else {
            fmi3Instance i = F(fmi3InstantiateCoSimulation)("thread", token, resources, fmi3False, fmi3False,
                                                            fmi3False, fmi3False, NULL, 0, NULL, log3, NULL);
            if (!i) { (*failed)++; continue; }
            fmi3FMUState s = NULL;
            *failed += F(fmi3EnterInitializationMode)(i, fmi3False, 0, 0.0, fmi3False, 0) != fmi3OK;
            *failed += F(fmi3ExitInitializationMode)(i) != fmi3OK;
            *failed += step3(i, 0.0, 0.01) != fmi3OK;
            *failed += F(fmi3GetFMUState)(i, &s) != fmi3OK;
            *failed += F(fmi3SetFMUState)(i, s) != fmi3OK;
            if (round % 2) *failed += F(fmi3FreeFMUState)(i, &s) != fmi3OK;
            F(fmi3FreeInstance)(i);
            *failed += step3(i, 0.01, 0.01) != fmi3Error;
        }
    }
    return NULL;
}
static void t_threads(void) {
    pthread_t threads[THREADS];
    int failed[THREADS] = {0};
    sym(version == 2 ? "fmi2Instantiate" : "fmi3InstantiateCoSimulation");
    for (int k = 0; k < THREADS; k++) need("pthread_create", pthread_create(&threads[k], NULL, worker, &failed[k]) == 0);
    int total = 0;
    for (int k = 0; k < THREADS; k++) {
        pthread_join(threads[k], NULL);
        total += failed[k];
    }
    report("calls-not-as-expected", total, 0);
}

#define C2(fn, cold) {#fn, 2, cold, fn}
#define C3(fn, cold) {#fn, 3, cold, fn}
static const Case cases[] = {
    C2(i2_null_name, 1), C2(i2_null_functions, 1), C2(i2_null_logger, 1), C2(n2_step, 1),
    C2(n2_setup, 0), C2(n2_enter, 0), C2(n2_exit, 0), C2(n2_step, 0), C2(n2_terminate, 0), C2(n2_reset, 0),
    C2(n2_free, 0), C2(n2_get, 0), C2(n2_set, 0), C2(n2_getstate, 0), C2(n2_debug, 0), C2(n2_status, 0),
    C2(g2_garbage_instance, 0),
    C2(i2_null_name, 0), C2(i2_null_functions, 0), C2(i2_null_guid, 0), C2(i2_null_logger, 0),
    C2(i2_model_exchange, 0),
    C2(p2_debug_null_categories, 0), C2(p2_debug_null_category, 0), C2(p2_debug_ok, 0), C2(p2_getstate_null, 0),
    C2(p2_setstate_null, 0), C2(p2_setstate_bogus, 0), C2(p2_getstate_bogus_reuse, 0), C2(p2_freestate_null, 0),
    C2(p2_freestate_twice, 0), C2(p2_state_other_instance, 0), C2(p2_size_null, 0), C2(p2_serialize_small, 0),
    C2(p2_deserialize_garbage, 0), C2(p2_deserialize_damaged, 0), C2(p2_roundtrip, 0), C2(p2_getreal_null, 0),
    C2(p2_setstring_null, 0), C2(p2_status_null, 0),
    C2(f2_free_twice, 0), C2(f2_use_after_free, 0), C2(f2_free_then_new, 0),
    C2(s2_terminate_instantiated, 0), C2(s2_terminate_initmode, 0), C2(s2_terminate_twice, 0),
    C2(s2_after_fatal, 0), C2(s2_fatal_logged, 0), C2(s2_step_instantiated, 0), C2(s2_step_initmode, 0),
    C2(s2_step_terminated, 0), C2(s2_step_not_at_start, 0), C2(s2_init_twice, 0), C2(s2_exit_instantiated, 0),
    C2(s2_setreal_terminated, 0), C2(s2_get_instantiated, 0), C2(s2_status_instantiated, 0), C2(s2_model_exchange_calls, 0),
    C2(s2_unsupported, 0), C2(t_threads, 0),
    C3(i3_null_name, 1), C3(i3_null_log, 1), C3(n3_step, 1), C3(i3_scheduled, 1),
    C3(n3_step, 0), C3(n3_enter, 0), C3(n3_exit, 0), C3(n3_terminate, 0), C3(n3_reset, 0), C3(n3_free, 0),
    C3(n3_get, 0), C3(n3_derivatives, 0), C3(n3_getstate, 0), C3(n3_debug, 0), C3(n3_number, 0), C3(n3_update, 0),
    C3(g3_garbage_instance, 0),
    C3(i3_null_name, 0), C3(i3_null_token, 0), C3(i3_null_log, 0), C3(i3_scheduled, 0), C3(i3_event_mode, 0),
    C3(p3_step_null_outputs, 0), C3(p3_debug_null_categories, 0), C3(p3_number_null, 0), C3(p3_getstate_null, 0),
    C3(p3_setstate_bogus, 0), C3(p3_freestate_twice, 0), C3(p3_serialize_bad, 0), C3(p3_deserialize_bad, 0),
    C3(p3_roundtrip, 0), C3(p3_values_null, 0),
    C3(m3_derivatives_instantiated, 0), C3(m3_states_instantiated, 0), C3(m3_derivatives_initmode, 0),
    C3(m3_wrong_counts, 0), C3(m3_completed_instantiated, 0), C3(m3_completed_null, 0), C3(m3_update_null, 0),
    C3(m3_mode_errors, 0), C3(m3_cs_calls_me, 0),
    C3(f3_free_twice, 0), C3(f3_use_after_free, 0), C3(f3_free_then_new, 0),
    C3(s3_terminate_instantiated, 0), C3(s3_terminate_twice, 0), C3(s3_after_fatal, 0), C3(s3_fatal_logged, 0),
    C3(s3_step_instantiated, 0), C3(s3_step_terminated, 0), C3(s3_step_not_at_start, 0), C3(s3_init_twice, 0),
    C3(s3_exit_instantiated, 0), C3(s3_get_instantiated, 0), C3(s3_configuration, 0), C3(s3_setfloat_terminated, 0), C3(s3_unsupported, 0),
    C3(t_threads, 0),
};

/* One ordinary run in the parent: the processes forked later start with Python running. */
static void warm_up(void) {
    current = "warm-up";
    if (version == 2) {
        fmi2Component c = init2();
        need("fmi2DoStep", F(fmi2DoStep)(c, 0.0, 0.01, fmi2True) == fmi2OK);
        F(fmi2FreeInstance)(c);
    } else {
        fmi3Instance i = cs3();
        init3(i);
        need("fmi3DoStep", step3(i, 0.0, 0.01) == fmi3OK);
        F(fmi3FreeInstance)(i);
        i = ct3();
        F(fmi3FreeInstance)(i);
    }
}

static int selected(const Case *c, int argc, char **argv) {
    if (c->version != version) return 0;
    if (argc <= 8) return 1;
    for (int k = 8; k < argc; k++)
        if (!strncmp(c->name, argv[k], strlen(argv[k]))) return 1;
    return 0;
}

int main(int argc, char **argv) {
    if (argc < 8) {
        fprintf(stderr, "usage: %s VERSION LIBRARY RESOURCES TOKEN VR_PARAMETER VR_OUTPUT VR_STRING [CASE...]\n",
                argv[0]);
        return 2;
    }
    version = atoi(argv[1]);
    lib_path = argv[2];
    resources = argv[3];
    token = argv[4];
    vr_param = (unsigned)atoi(argv[5]);
    vr_out = (unsigned)atoi(argv[6]);
    vr_string = (unsigned)atoi(argv[7]);
    int n = 0, crashes = 0, hangs = 0, wrong_total = 0;
    for (int pass = 0; pass < 2; pass++) { /* 0: cold cases, 1: the rest after the warm-up */
        if (pass == 1) warm_up();
        for (size_t k = 0; k < sizeof cases / sizeof cases[0]; k++) {
            const Case *c = &cases[k];
            if (c->cold != (pass == 0) || !selected(c, argc, argv)) continue;
            n++;
            int out[2];
            if (pipe(out) != 0) return 2;
            fflush(stdout);
            fflush(stderr);
            pid_t pid = fork();
            if (pid == 0) {
                close(out[0]);
                dup2(out[1], STDOUT_FILENO);
                alarm(CASE_SECONDS);
                current = c->name;
                c->run();
                fflush(stdout);
                _exit(0);
            }
            close(out[1]);
            char buffer[4096];
            FILE *in = fdopen(out[0], "r");
            while (in && fgets(buffer, sizeof buffer, in)) {
                if (strstr(buffer, " WRONG\n")) wrong_total++;
                fputs(buffer, stdout);
            }
            if (in) fclose(in);
            int status = 0;
            waitpid(pid, &status, 0);
            if (WIFSIGNALED(status) && WTERMSIG(status) == SIGALRM) {
                hangs++;
                printf("hang %s\n", c->name);
            } else if (WIFSIGNALED(status)) {
                crashes++;
                printf("crash %s signal %d\n", c->name, WTERMSIG(status));
            } else if (WEXITSTATUS(status) != 0) {
                wrong_total++;
                printf("died %s exit %d\n", c->name, WEXITSTATUS(status));
            }
            fflush(stdout);
        }
    }
    printf("summary version %d cases %d crashes %d hangs %d wrong %d\n", version, n, crashes, hangs, wrong_total);
    return crashes || hangs || wrong_total ? 1 : 0;
}
