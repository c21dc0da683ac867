/* The FMU's FMI 2.0 binary: a shim over pythonfmu's library (libpythonfmu-export.so).
 *
 * fmi2Instantiate makes sure a Python interpreter runs in the process (pyhost.c), loads
 * pythonfmu's library beside this one and forwards the FMI calls to it, so the FMU loads in
 * any FMI host, Python or not, without LD_PRELOAD or environment variables.
 *
 * The shim is also the FMU's entry guard against a host's mistakes, which pythonfmu's
 * library does not survive (it dereferences every pointer it is given): as the Modelica
 * Reference-FMUs do in each call, it looks the instance up (guard.c: NULL, freed or foreign
 * handles are refused), checks the call against the FMI 2.0 Co-Simulation state machine and
 * every pointer argument, and only then forwards. Refusals return fmi2Error with a logged
 * reason; after fmi2Fatal only fmi2FreeInstance is accepted. The instance and FMU state
 * handles the host sees are the shim's own, serialized FMU states are framed and checked
 * (guard.h), and pythonfmu logs through the shim, which passes errors and warnings to the
 * host whatever the debug flag (pythonfmu drops every message when loggingOn is false) and
 * other messages only when debug logging is on. Calls with output arguments write every
 * output first, whatever the host pre-set; the library then overwrites what it computes. */
#define _GNU_SOURCE
#include <dlfcn.h>
#include <stdarg.h>
#include <stddef.h>
#include <stdint.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include <limits.h>

#include "fmi2Functions.h"
#include "fmuargs.h"
#include "guard.h"
#include "pyhost.h"

/* Every function of pythonfmu's library the shim calls: X(name). */
#define INNER_FUNCTIONS(X) \
    X(fmi2Instantiate) X(fmi2FreeInstance) X(fmi2SetupExperiment) X(fmi2EnterInitializationMode) \
    X(fmi2ExitInitializationMode) X(fmi2Terminate) X(fmi2Reset) X(fmi2GetReal) X(fmi2GetInteger) \
    X(fmi2GetBoolean) X(fmi2GetString) X(fmi2SetReal) X(fmi2SetInteger) X(fmi2SetBoolean) X(fmi2SetString) \
    X(fmi2GetFMUstate) X(fmi2SetFMUstate) X(fmi2FreeFMUstate) X(fmi2SerializedFMUstateSize) \
    X(fmi2SerializeFMUstate) X(fmi2DeSerializeFMUstate) X(fmi2DoStep) X(fmi2GetStatus) X(fmi2GetRealStatus) \
    X(fmi2GetIntegerStatus) X(fmi2GetBooleanStatus) X(fmi2GetStringStatus)

#define POINTER(name) static name##TYPE *p_##name;
INNER_FUNCTIONS(POINTER)

static void resolve(void *lib) {
#define RESOLVE(name) p_##name = (name##TYPE *)dlsym(lib, #name);
    INNER_FUNCTIONS(RESOLVE)
}

/* ---- instances and FMU states ----------------------------------------------------------- */

/* The FMI 2.0 Co-Simulation states, as bits (an allowed set is their union). */
enum { INSTANTIATED = 1, INITIALIZATION = 2, STEP = 4, TERMINATED = 8, FATAL = 16 };
#define ALIVE (INSTANTIATED | INITIALIZATION | STEP | TERMINATED)
#define KIND_INSTANCE 0x48433249u
#define KIND_STATE 0x48433253u

/* The declared log categories (modelDescription.xml), as bits for fmi2SetDebugLogging. */
static const char *const CATEGORIES[] = {"logStatusWarning", "logStatusDiscard", "logStatusError",
                                         "logStatusFatal", "logAll"};
#define N_CATEGORIES (sizeof CATEGORIES / sizeof CATEGORIES[0])
#define LOG_ALL (1u << 4)

typedef struct State State;

typedef struct {
    uint32_t kind;                /* KIND_INSTANCE while live */
    int state;
    fmi2Component inner;          /* pythonfmu's component */
    fmi2CallbackFunctions host;   /* the host's callbacks (a copy) */
    fmi2CallbackFunctions mine;   /* what pythonfmu gets: the shim's logger, this instance */
    char *name;
    int loggingOn;
    unsigned categories;          /* enabled categories; 0: all */
    State *states;                /* the live FMU states taken of this instance */
} Instance;

struct State {
    uint32_t kind;                /* KIND_STATE while live */
    Instance *owner;
    fmi2FMUstate inner;           /* pythonfmu's state */
    int mode;                     /* the instance's state when it was taken */
    State *prev, *next;
};

static const char *category_of(fmi2Status status) {
    switch (status) {
    case fmi2Warning: return "logStatusWarning";
    case fmi2Discard: return "logStatusDiscard";
    case fmi2Error: return "logStatusError";
    case fmi2Fatal: return "logStatusFatal";
    default: return "logAll";
    }
}

/* A message to the host: problems always, the rest only with debug logging on. */
static void emit(Instance *I, fmi2Status status, const char *category, const char *message) {
    if (!I->host.logger) return;
    if (status == fmi2OK || status == fmi2Pending) {
        if (!I->loggingOn || (I->categories && !(I->categories & LOG_ALL))) return;
    }
    if (!category || !*category) category = category_of(status);
    I->host.logger(I->host.componentEnvironment, I->name, status, category, "%s", message ? message : "");
}

/* pythonfmu's logger: its "format" is the message itself (it passes no arguments); the
 * host gets the text as the argument of "%s" (it carries user data: a road_file path with a
 * '%'), a declared category (pythonfmu passes NULL with its fatal status) and a name. */
static void relay(fmi2ComponentEnvironment env, fmi2String name, fmi2Status status, fmi2String category,
                  fmi2String message, ...) {
    (void)name;
    emit((Instance *)env, status, category, message);
}

static void relay_step_finished(fmi2ComponentEnvironment env, fmi2Status status) {
    const Instance *I = env;
    if (I->host.stepFinished) I->host.stepFinished(I->host.componentEnvironment, status);
}

static fmi2Status refuse(Instance *I, const char *fmt, ...) {
    char text[600];
    va_list ap;
    va_start(ap, fmt);
    vsnprintf(text, sizeof text, fmt, ap);
    va_end(ap);
    emit(I, fmi2Error, "logStatusError", text);
    return fmi2Error;
}

static Instance *instance_of(const void *c) {
    Instance *I = guard_live(c) ? (Instance *)c : NULL;
    return I && I->kind == KIND_INSTANCE ? I : NULL;
}

static State *state_of(const void *s) {
    State *S = guard_live(s) ? (State *)s : NULL;
    return S && S->kind == KIND_STATE ? S : NULL;
}

static const char *where(int state) {
    switch (state) {
    case INSTANTIATED: return "in state 'instantiated' (before fmi2EnterInitializationMode)";
    case INITIALIZATION: return "in Initialization Mode";
    case STEP: return "in state 'slaveInitialized' (after fmi2ExitInitializationMode)";
    case TERMINATED: return "in state 'terminated'";
    default: return "after a call returned fmi2Fatal (then only fmi2FreeInstance is allowed)";
    }
}

/* The instance of c, allowed in the states `allowed`: else return the refusal. A handle the
 * shim did not hand out (NULL, freed, garbage) has no logger to tell: fmi2Error only. */
#define ENTER(fn, allowed) \
    Instance *I = instance_of(c); \
    if (!I) return fmi2Error; \
    if (!(I->state & (allowed))) return refuse(I, "%s is not allowed %s", #fn, where(I->state))

static fmi2Status missing(Instance *I, const char *name) {
    return refuse(I, "libpythonfmu-export.so has no %s", name);
}
#define INNER(name, args) (p_##name ? p_##name args : missing(I, #name))

/* The library's status; the instance moves to `next` (0: stays) if the call succeeded. */
static fmi2Status after(Instance *I, fmi2Status status, int next) {
    if (status == fmi2Fatal) I->state = FATAL;
    else if (status <= fmi2Warning && next) I->state = next;
    return status;
}

static void free_inner_state(Instance *owner, fmi2FMUstate inner) {
    if (p_fmi2FreeFMUstate && inner) p_fmi2FreeFMUstate(owner->inner, &inner);
}

static State *new_state(Instance *I, fmi2FMUstate inner, int mode) {
    State *S = calloc(1, sizeof *S);
    if (!S) return NULL;
    S->kind = KIND_STATE;
    S->owner = I;
    S->inner = inner;
    S->mode = mode;
    S->next = I->states;
    if (I->states) I->states->prev = S;
    I->states = S;
    guard_register(S);
    return S;
}

static void drop_state(State *S) {
    Instance *owner = S->owner;
    if (S->prev) S->prev->next = S->next;
    else owner->states = S->next;
    if (S->next) S->next->prev = S->prev;
    S->kind = 0;
    guard_forget(S);
    free_inner_state(owner, S->inner);
}

/* A fresh FMU state into *out, or the one *out names overwritten (FMI: a non-NULL *FMUstate
 * is a state to reuse). */
static fmi2Status keep_state(Instance *I, State *old, fmi2FMUstate inner, int mode, fmi2FMUstate *out) {
    if (old) {
        free_inner_state(old->owner, old->inner);
        old->inner = inner;
        old->mode = mode;
        return fmi2OK;
    }
    State *S = new_state(I, inner, mode);
    if (!S) {
        free_inner_state(I, inner);
        return refuse(I, "no memory for an FMU state");
    }
    *out = S;
    return fmi2OK;
}

/* ---- instantiate and free ----------------------------------------------------------------- */

typedef struct {
    const fmi2CallbackFunctions *functions;
    fmi2String name;
    fmi2Boolean loggingOn;
} LogTarget;

static void log_to_host(void *env, int error, const char *message) {
    const LogTarget *t = env;
    if (!t->functions || !t->functions->logger || (!error && !t->loggingOn)) return;
    t->functions->logger(t->functions->componentEnvironment, t->name ? t->name : "", error ? fmi2Error : fmi2OK,
                         error ? "logStatusError" : "logAll", "%s", message);
}

const char *fmi2GetTypesPlatform(void) { return fmi2TypesPlatform; }
const char *fmi2GetVersion(void) { return fmi2Version; }

fmi2Component fmi2Instantiate(fmi2String instanceName, fmi2Type fmuType, fmi2String fmuGUID,
                              fmi2String fmuResourceLocation, const fmi2CallbackFunctions *functions,
                              fmi2Boolean visible, fmi2Boolean loggingOn) {
    LogTarget target = {functions, instanceName, loggingOn};
    /* What pythonfmu's library does not check (it crashes on a NULL name, callbacks or
     * resource location, or an unusual one, and takes any GUID and either interface type). */
    char uri[PATH_MAX + 16], why[PATH_MAX + 256];
    if (!functions) return NULL; /* FMI 2.0 requires them: there is no logger to say why */
    if (!instanceName || !*instanceName) {
        log_to_host(&target, 1, "fmi2Instantiate: instanceName must be a non-empty string");
        return NULL;
    }
    if (fmuType != fmi2CoSimulation) {
        log_to_host(&target, 1, "fmi2Instantiate: fmuType must be fmi2CoSimulation: this FMU has "
                                "no Model Exchange interface in FMI 2.0 (its FMI 3.0 twin has)");
        return NULL;
    }
    if (!fmuargs_token_ok("guid", fmuGUID, why, sizeof why) ||
        !fmuargs_resource_uri(fmuResourceLocation, uri, sizeof uri, why, sizeof why)) {
        log_to_host(&target, 1, why);
        return NULL;
    }
    void *lib = pyhost_load(log_to_host, &target);
    if (!lib) return NULL;
    if (!p_fmi2Instantiate) resolve(lib);
    if (!p_fmi2Instantiate) {
        log_to_host(&target, 1, "libpythonfmu-export.so has no fmi2Instantiate");
        return NULL;
    }
    Instance *I = calloc(1, sizeof *I);
    char *name = strdup(instanceName);
    if (!I || !name) {
        free(I);
        free(name);
        log_to_host(&target, 1, "fmi2Instantiate: no memory for an instance");
        return NULL;
    }
    I->kind = KIND_INSTANCE;
    I->state = INSTANTIATED;
    I->host = *functions;
    I->name = name;
    I->loggingOn = loggingOn != fmi2False;
    I->mine = (fmi2CallbackFunctions){relay, functions->allocateMemory, functions->freeMemory,
                                      functions->stepFinished ? relay_step_finished : NULL, I};
    /* pythonfmu logs nothing at all with loggingOn = false: it always logs to the shim, which filters */
    I->inner = p_fmi2Instantiate(name, fmuType, fmuGUID, uri, &I->mine, visible, fmi2True);
    if (!I->inner) {
        free(name);
        free(I);
        return NULL;
    }
    guard_register(I);
    return I;
}

void fmi2FreeInstance(fmi2Component c) {
    Instance *I = instance_of(c);
    if (!I) return; /* NULL, freed before, or not an instance: nothing to free */
    guard_forget(I); /* from here on every call with c is refused */
    while (I->states) drop_state(I->states);
    if (p_fmi2FreeInstance) p_fmi2FreeInstance(I->inner);
    I->kind = 0;
    free(I->name);
    I->name = NULL;
}

/* ---- the life cycle ------------------------------------------------------------------------- */

fmi2Status fmi2SetDebugLogging(fmi2Component c, fmi2Boolean loggingOn, size_t nCategories,
                               const fmi2String categories[]) {
    ENTER(fmi2SetDebugLogging, ALIVE);
    if (nCategories && !categories) return refuse(I, "fmi2SetDebugLogging: categories is NULL (nCategories = %zu)", nCategories);
    unsigned mask = 0;
    for (size_t i = 0; i < nCategories; i++) {
        size_t k = 0;
        if (!categories[i]) return refuse(I, "fmi2SetDebugLogging: categories[%zu] is NULL", i);
        while (k < N_CATEGORIES && strcmp(categories[i], CATEGORIES[k])) k++;
        if (k == N_CATEGORIES)
            return refuse(I, "fmi2SetDebugLogging: unknown log category '%s' (this FMU has logStatusWarning, "
                             "logStatusDiscard, logStatusError, logStatusFatal, logAll)", categories[i]);
        mask |= 1u << k;
    }
    I->loggingOn = loggingOn != fmi2False;
    I->categories = mask;
    return fmi2OK;
}

fmi2Status fmi2SetupExperiment(fmi2Component c, fmi2Boolean toleranceDefined, fmi2Real tolerance,
                               fmi2Real startTime, fmi2Boolean stopTimeDefined, fmi2Real stopTime) {
    ENTER(fmi2SetupExperiment, INSTANTIATED);
    return after(I, INNER(fmi2SetupExperiment, (I->inner, toleranceDefined, tolerance, startTime, stopTimeDefined,
                                                stopTime)), 0);
}

fmi2Status fmi2EnterInitializationMode(fmi2Component c) {
    ENTER(fmi2EnterInitializationMode, INSTANTIATED);
    return after(I, INNER(fmi2EnterInitializationMode, (I->inner)), INITIALIZATION);
}

fmi2Status fmi2ExitInitializationMode(fmi2Component c) {
    ENTER(fmi2ExitInitializationMode, INITIALIZATION);
    return after(I, INNER(fmi2ExitInitializationMode, (I->inner)), STEP);
}

fmi2Status fmi2Terminate(fmi2Component c) {
    ENTER(fmi2Terminate, STEP);
    return after(I, INNER(fmi2Terminate, (I->inner)), TERMINATED);
}

fmi2Status fmi2Reset(fmi2Component c) {
    ENTER(fmi2Reset, ALIVE);
    return after(I, INNER(fmi2Reset, (I->inner)), INSTANTIATED);
}

fmi2Status fmi2DoStep(fmi2Component c, fmi2Real currentCommunicationPoint, fmi2Real communicationStepSize,
                      fmi2Boolean noSetFMUStatePriorToCurrentPoint) {
    /* A refused step (fmi2Discard from the slave: pythonfmu has no fmi2Error) leaves the
     * state at currentCommunicationPoint, so the instance stays in slaveInitialized. */
    ENTER(fmi2DoStep, STEP);
    return after(I, INNER(fmi2DoStep, (I->inner, currentCommunicationPoint, communicationStepSize,
                                       noSetFMUStatePriorToCurrentPoint)), 0);
}

/* ---- values ------------------------------------------------------------------------------- */

#define GETTERS (INITIALIZATION | STEP | TERMINATED)
#define SETTERS (INSTANTIATED | INITIALIZATION | STEP)

#define VALUES(name, allowed, type) \
    fmi2Status name(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, type value[]) { \
        ENTER(name, allowed); \
        if (nvr && (!vr || !value)) return refuse(I, #name ": %s is NULL (nvr = %zu)", vr ? "value" : "vr", nvr); \
        if (!nvr) return fmi2OK; \
        return after(I, INNER(name, (I->inner, vr, nvr, value)), 0); \
    }
VALUES(fmi2GetReal, GETTERS, fmi2Real)
VALUES(fmi2GetInteger, GETTERS, fmi2Integer)
VALUES(fmi2GetBoolean, GETTERS, fmi2Boolean)
VALUES(fmi2GetString, GETTERS, fmi2String)
VALUES(fmi2SetReal, SETTERS, const fmi2Real)
VALUES(fmi2SetInteger, SETTERS, const fmi2Integer)
VALUES(fmi2SetBoolean, SETTERS, const fmi2Boolean)

fmi2Status fmi2SetString(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, const fmi2String value[]) {
    ENTER(fmi2SetString, SETTERS);
    if (nvr && (!vr || !value)) return refuse(I, "fmi2SetString: %s is NULL (nvr = %zu)", vr ? "value" : "vr", nvr);
    for (size_t i = 0; i < nvr; i++)
        if (!value[i]) return refuse(I, "fmi2SetString: value[%zu] is NULL (valueReference %u)", i, vr[i]);
    if (!nvr) return fmi2OK;
    return after(I, INNER(fmi2SetString, (I->inner, vr, nvr, value)), 0);
}

/* ---- FMU states ----------------------------------------------------------------------------- */

fmi2Status fmi2GetFMUstate(fmi2Component c, fmi2FMUstate *FMUstate) {
    ENTER(fmi2GetFMUstate, ALIVE);
    if (!FMUstate) return refuse(I, "fmi2GetFMUstate: FMUstate is NULL");
    State *old = NULL;
    if (*FMUstate && !(old = state_of(*FMUstate)))
        return refuse(I, "fmi2GetFMUstate: *FMUstate is not an FMU state of this FMU (NULL asks for a new one)");
    fmi2FMUstate inner = NULL;
    fmi2Status status = after(I, INNER(fmi2GetFMUstate, (I->inner, &inner)), 0);
    if (status > fmi2Warning) return status;
    fmi2Status kept = keep_state(I, old, inner, I->state, FMUstate);
    return kept > status ? kept : status;
}

fmi2Status fmi2SetFMUstate(fmi2Component c, fmi2FMUstate FMUstate) {
    ENTER(fmi2SetFMUstate, ALIVE);
    State *S = state_of(FMUstate);
    if (!S)
        return refuse(I, "fmi2SetFMUstate: FMUstate is not an FMU state of this FMU (NULL, freed, or never "
                         "returned by fmi2GetFMUstate or fmi2DeSerializeFMUstate)");
    return after(I, INNER(fmi2SetFMUstate, (I->inner, S->inner)), S->mode);
}

fmi2Status fmi2FreeFMUstate(fmi2Component c, fmi2FMUstate *FMUstate) {
    ENTER(fmi2FreeFMUstate, ALIVE);
    if (!FMUstate) return refuse(I, "fmi2FreeFMUstate: FMUstate is NULL");
    if (!*FMUstate) return fmi2OK; /* FMI: nothing to free */
    State *S = state_of(*FMUstate);
    if (!S) return refuse(I, "fmi2FreeFMUstate: *FMUstate is not a live FMU state of this FMU (freed twice?)");
    drop_state(S);
    *FMUstate = NULL;
    return fmi2OK;
}

/* The size of the state's payload (pythonfmu's serialization), 0 after a refusal. */
static size_t payload_size(Instance *I, State *S, fmi2Status *status) {
    size_t n = 0;
    *status = after(I, INNER(fmi2SerializedFMUstateSize, (I->inner, S->inner, &n)), 0);
    return *status <= fmi2Warning ? n : 0;
}

fmi2Status fmi2SerializedFMUstateSize(fmi2Component c, fmi2FMUstate FMUstate, size_t *size) {
    if (size) *size = 0;
    ENTER(fmi2SerializedFMUstateSize, ALIVE);
    if (!size) return refuse(I, "fmi2SerializedFMUstateSize: size is NULL");
    State *S = state_of(FMUstate);
    if (!S) return refuse(I, "fmi2SerializedFMUstateSize: FMUstate is not a live FMU state of this FMU");
    fmi2Status status;
    size_t n = payload_size(I, S, &status);
    if (status <= fmi2Warning) *size = n + GUARD_FRAME;
    return status;
}

fmi2Status fmi2SerializeFMUstate(fmi2Component c, fmi2FMUstate FMUstate, fmi2Byte serializedState[], size_t size) {
    ENTER(fmi2SerializeFMUstate, ALIVE);
    State *S = state_of(FMUstate);
    if (!S) return refuse(I, "fmi2SerializeFMUstate: FMUstate is not a live FMU state of this FMU");
    if (!serializedState) return refuse(I, "fmi2SerializeFMUstate: serializedState is NULL");
    fmi2Status status;
    size_t n = payload_size(I, S, &status);
    if (status > fmi2Warning) return status;
    if (size < n + GUARD_FRAME)
        return refuse(I, "fmi2SerializeFMUstate: size = %zu bytes, the state needs %zu (fmi2SerializedFMUstateSize)",
                      size, n + GUARD_FRAME);
    unsigned char *out = (unsigned char *)serializedState;
    status = after(I, INNER(fmi2SerializeFMUstate, (I->inner, S->inner, (fmi2Byte *)out + GUARD_FRAME, n)), 0);
    if (status <= fmi2Warning) guard_frame(out, 2, (unsigned)S->mode, out + GUARD_FRAME, n);
    return status;
}

fmi2Status fmi2DeSerializeFMUstate(fmi2Component c, const fmi2Byte serializedState[], size_t size,
                                   fmi2FMUstate *FMUstate) {
    ENTER(fmi2DeSerializeFMUstate, ALIVE);
    if (!serializedState) return refuse(I, "fmi2DeSerializeFMUstate: serializedState is NULL");
    if (!FMUstate) return refuse(I, "fmi2DeSerializeFMUstate: FMUstate is NULL");
    State *old = NULL;
    if (*FMUstate && !(old = state_of(*FMUstate)))
        return refuse(I, "fmi2DeSerializeFMUstate: *FMUstate is not an FMU state of this FMU (NULL asks for a new one)");
    char why[256];
    unsigned mode = 0;
    size_t n = 0;
    const unsigned char *bytes = (const unsigned char *)serializedState;
    if (!guard_unframe(bytes, size, 2, &mode, &n, why, sizeof why)) return refuse(I, "fmi2DeSerializeFMUstate: %s", why);
    if (mode != INSTANTIATED && mode != INITIALIZATION && mode != STEP && mode != TERMINATED)
        return refuse(I, "fmi2DeSerializeFMUstate: the serialized FMU state names no state of the FMI state machine");
    fmi2FMUstate inner = NULL;
    fmi2Status status = after(I, INNER(fmi2DeSerializeFMUstate, (I->inner, (const fmi2Byte *)bytes + GUARD_FRAME, n,
                                                                 &inner)), 0);
    if (status > fmi2Warning) return status;
    fmi2Status kept = keep_state(I, old, inner, (int)mode, FMUstate);
    return kept > status ? kept : status;
}

/* ---- what this FMU does not provide ----------------------------------------------------------- */

#define ALL (ALIVE | FATAL)
#define NO_ME "this FMU has no Model Exchange interface in FMI 2.0 (its FMI 3.0 twin has)"

fmi2Status fmi2GetDirectionalDerivative(fmi2Component c, const fmi2ValueReference vUnknown_ref[], size_t nUnknown,
                                        const fmi2ValueReference vKnown_ref[], size_t nKnown,
                                        const fmi2Real dvKnown[], fmi2Real dvUnknown[]) {
    ENTER(fmi2GetDirectionalDerivative, ALL);
    return refuse(I, "fmi2GetDirectionalDerivative: not provided (providesDirectionalDerivative = false)");
}
fmi2Status fmi2SetRealInputDerivatives(fmi2Component c, const fmi2ValueReference vr[], size_t nvr,
                                       const fmi2Integer order[], const fmi2Real value[]) {
    ENTER(fmi2SetRealInputDerivatives, ALL);
    return refuse(I, "fmi2SetRealInputDerivatives: not provided (canInterpolateInputs = false)");
}
fmi2Status fmi2GetRealOutputDerivatives(fmi2Component c, const fmi2ValueReference vr[], size_t nvr,
                                        const fmi2Integer order[], fmi2Real value[]) {
    ENTER(fmi2GetRealOutputDerivatives, ALL);
    return refuse(I, "fmi2GetRealOutputDerivatives: not provided (maxOutputDerivativeOrder = 0)");
}
fmi2Status fmi2CancelStep(fmi2Component c) {
    ENTER(fmi2CancelStep, ALL);
    return refuse(I, "fmi2CancelStep: fmi2DoStep never returns fmi2Pending here: no step to cancel");
}
fmi2Status fmi2EnterEventMode(fmi2Component c) {
    ENTER(fmi2EnterEventMode, ALL);
    return refuse(I, "fmi2EnterEventMode: " NO_ME);
}
fmi2Status fmi2NewDiscreteStates(fmi2Component c, fmi2EventInfo *info) {
    if (info) {
        info->newDiscreteStatesNeeded = fmi2False;
        info->terminateSimulation = fmi2False;
        info->nominalsOfContinuousStatesChanged = fmi2False;
        info->valuesOfContinuousStatesChanged = fmi2False;
        info->nextEventTimeDefined = fmi2False;
        info->nextEventTime = 0.0;
    }
    ENTER(fmi2NewDiscreteStates, ALL);
    return refuse(I, "fmi2NewDiscreteStates: " NO_ME);
}
fmi2Status fmi2EnterContinuousTimeMode(fmi2Component c) {
    ENTER(fmi2EnterContinuousTimeMode, ALL);
    return refuse(I, "fmi2EnterContinuousTimeMode: " NO_ME);
}
fmi2Status fmi2CompletedIntegratorStep(fmi2Component c, fmi2Boolean noSetFMUStatePriorToCurrentPoint,
                                       fmi2Boolean *enterEventMode, fmi2Boolean *terminateSimulation) {
    if (enterEventMode) *enterEventMode = fmi2False;
    if (terminateSimulation) *terminateSimulation = fmi2False;
    ENTER(fmi2CompletedIntegratorStep, ALL);
    return refuse(I, "fmi2CompletedIntegratorStep: " NO_ME);
}
fmi2Status fmi2SetTime(fmi2Component c, fmi2Real time) {
    ENTER(fmi2SetTime, ALL);
    return refuse(I, "fmi2SetTime: " NO_ME);
}
#define NO_ME_ARRAY(name, type) \
    fmi2Status name(fmi2Component c, type x[], size_t n) { \
        ENTER(name, ALL); \
        return refuse(I, #name ": " NO_ME); \
    }
NO_ME_ARRAY(fmi2SetContinuousStates, const fmi2Real)
NO_ME_ARRAY(fmi2GetDerivatives, fmi2Real)
NO_ME_ARRAY(fmi2GetEventIndicators, fmi2Real)
NO_ME_ARRAY(fmi2GetContinuousStates, fmi2Real)
NO_ME_ARRAY(fmi2GetNominalsOfContinuousStates, fmi2Real)

/* ---- status queries: an answer is written even where the query is refused ------------------- */

#define STATUS(name, type, none) \
    fmi2Status name(fmi2Component c, const fmi2StatusKind s, type *value) { \
        if (value) *value = none; \
        ENTER(name, STEP | TERMINATED); \
        if (!value) return refuse(I, #name ": value is NULL"); \
        return after(I, INNER(name, (I->inner, s, value)), 0); \
    }
STATUS(fmi2GetStatus, fmi2Status, fmi2OK)
STATUS(fmi2GetRealStatus, fmi2Real, 0.0)
STATUS(fmi2GetIntegerStatus, fmi2Integer, 0)
STATUS(fmi2GetBooleanStatus, fmi2Boolean, fmi2False)
STATUS(fmi2GetStringStatus, fmi2String, "")
