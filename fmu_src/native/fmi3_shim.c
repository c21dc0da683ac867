/* The FMU's FMI 3.0 binary: a shim over pythonfmu3's library (libpythonfmu-export.so).
 *
 * The fmi3Instantiate* calls make sure a Python interpreter runs in the process
 * (pyhost.c), load pythonfmu3's library beside this one and forward the FMI calls to it, so
 * the FMU loads in any FMI host, Python or not, without LD_PRELOAD or environment variables.
 *
 * The shim is also the FMU's entry guard against a host's mistakes, which pythonfmu3's
 * library does not survive (it dereferences every pointer it is given, and the functions it
 * does not implement throw a C++ exception through the C interface: abort): as the Modelica
 * Reference-FMUs do in each call, it looks the instance up (guard.c: NULL, freed or foreign
 * handles are refused), checks the call against the FMI 3.0 state machine of the instance's
 * interface (Model Exchange or Co-Simulation), every pointer and every array length, and
 * only then forwards. Refusals return fmi3Error with a logged reason; after fmi3Fatal only
 * fmi3FreeInstance is accepted. What this FMU does not have (other variable types, clocks,
 * derivatives, Scheduled Execution, Configuration Mode) is refused here. The instance and
 * FMU state handles the host sees are the shim's own, serialized FMU states are framed and
 * checked (guard.h), and pythonfmu3 logs through the shim, which passes every message with a
 * declared category, errors and warnings whatever the debug flag, the rest only when debug
 * logging is on. Calls with output flags write every flag first, whatever the host pre-set
 * (pythonfmu3 0.3.4 leaves discreteStatesNeedUpdate and nominalsOfContinuousStatesChanged
 * unwritten: a host that pre-sets them to true iterates fmi3UpdateDiscreteStates forever);
 * the library then overwrites what it computes. */
#define _GNU_SOURCE
#include <dlfcn.h>
#include <math.h>
#include <stdarg.h>
#include <stddef.h>
#include <stdint.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include <limits.h>

#include "fmi3Functions.h"
#include "fmuargs.h"
#include "guard.h"
#include "pyhost.h"

/* Value accessors of the types this FMU has: X(name, type). */
#define SUPPORTED_GETTERS(X) \
    X(fmi3GetFloat64, fmi3Float64) X(fmi3GetInt32, fmi3Int32) X(fmi3GetInt64, fmi3Int64) \
    X(fmi3GetUInt64, fmi3UInt64) X(fmi3GetBoolean, fmi3Boolean) X(fmi3GetString, fmi3String)
#define SUPPORTED_SETTERS(X) \
    X(fmi3SetFloat64, fmi3Float64) X(fmi3SetInt32, fmi3Int32) X(fmi3SetInt64, fmi3Int64) \
    X(fmi3SetUInt64, fmi3UInt64) X(fmi3SetBoolean, fmi3Boolean)

/* Every function of pythonfmu3's library the shim calls: X(name). */
#define INNER_FUNCTIONS(X) \
    X(fmi3InstantiateModelExchange) X(fmi3InstantiateCoSimulation) X(fmi3FreeInstance) \
    X(fmi3EnterInitializationMode) X(fmi3ExitInitializationMode) X(fmi3EnterEventMode) X(fmi3Terminate) \
    X(fmi3Reset) X(fmi3GetFloat64) X(fmi3GetInt32) X(fmi3GetInt64) X(fmi3GetUInt64) X(fmi3GetBoolean) \
    X(fmi3GetString) X(fmi3SetFloat64) X(fmi3SetInt32) X(fmi3SetInt64) X(fmi3SetUInt64) X(fmi3SetBoolean) \
    X(fmi3SetString) X(fmi3GetFMUState) X(fmi3SetFMUState) X(fmi3FreeFMUState) X(fmi3SerializedFMUStateSize) \
    X(fmi3SerializeFMUState) X(fmi3DeserializeFMUState) X(fmi3EnterContinuousTimeMode) \
    X(fmi3CompletedIntegratorStep) X(fmi3SetTime) X(fmi3SetContinuousStates) \
    X(fmi3GetContinuousStateDerivatives) X(fmi3GetEventIndicators) X(fmi3GetContinuousStates) \
    X(fmi3GetNominalsOfContinuousStates) X(fmi3GetNumberOfEventIndicators) X(fmi3GetNumberOfContinuousStates) \
    X(fmi3UpdateDiscreteStates) X(fmi3DoStep)

#define POINTER(name) static name##TYPE *p_##name;
INNER_FUNCTIONS(POINTER)

static void resolve(void *lib) {
#define RESOLVE(name) p_##name = (name##TYPE *)dlsym(lib, #name);
    INNER_FUNCTIONS(RESOLVE)
}

/* ---- instances and FMU states ----------------------------------------------------------- */

/* The FMI 3.0 states, as bits (an allowed set is their union). Co-Simulation without event
 * mode (hasEventMode = false) knows no Event Mode. */
enum {
    INSTANTIATED = 1, INITIALIZATION = 2, EVENT = 4, CONTINUOUS = 8, STEP = 16, TERMINATED = 32, FATAL = 64
};
#define ALIVE (INSTANTIATED | INITIALIZATION | EVENT | CONTINUOUS | STEP | TERMINATED)
#define ALL (ALIVE | FATAL)
#define GETTERS ALIVE
#define SETTERS (INSTANTIATED | INITIALIZATION | EVENT | CONTINUOUS | STEP)
#define KIND_INSTANCE 0x48433349u
#define KIND_STATE 0x48433353u
/* In a serialized state's frame: the state bit, the interface and whether a step was taken. */
#define FRAME_ME (1u << 8)
#define FRAME_STEPPED (1u << 9)

static const char *const CATEGORIES[] = {"logStatusWarning", "logStatusDiscard", "logStatusError",
                                         "logStatusFatal", "logAll"};
#define N_CATEGORIES (sizeof CATEGORIES / sizeof CATEGORIES[0])
#define LOG_ALL (1u << 4)

/* doStep takes the start time this close (Reference-FMUs compare with an epsilon too;
 * fmu_src/slave.py's TIME_TOLERANCE). */
#define TIME_TOLERANCE 1e-12

typedef struct State State;

typedef struct {
    uint32_t kind;                  /* KIND_INSTANCE while live */
    int state;
    int me;                         /* Model Exchange (else Co-Simulation) */
    fmi3Instance inner;             /* pythonfmu3's instance */
    fmi3InstanceEnvironment env;    /* the host's */
    fmi3LogMessageCallback logMessage;
    char *name;
    int loggingOn;
    unsigned categories;            /* enabled categories; 0: all */
    size_t n_states, n_indicators;  /* Model Exchange */
    double start_time;              /* fmi3EnterInitializationMode's */
    int stepped;                    /* a doStep succeeded since initialization */
    State *states;                  /* the live FMU states taken of this instance */
} Instance;

struct State {
    uint32_t kind;                  /* KIND_STATE while live */
    Instance *owner;
    fmi3FMUState inner;             /* pythonfmu3's state */
    int mode, me, stepped;          /* the instance's when it was taken */
    State *prev, *next;
};

static const char *category_of(fmi3Status status) {
    switch (status) {
    case fmi3Warning: return "logStatusWarning";
    case fmi3Discard: return "logStatusDiscard";
    case fmi3Error: return "logStatusError";
    case fmi3Fatal: return "logStatusFatal";
    default: return "logAll";
    }
}

/* A message to the host: problems always, the rest only with debug logging on. */
static void emit(Instance *I, fmi3Status status, const char *category, const char *message) {
    if (!I->logMessage) return;
    if (status == fmi3OK && (!I->loggingOn || (I->categories && !(I->categories & LOG_ALL)))) return;
    I->logMessage(I->env, status, category && *category ? category : category_of(status), message ? message : "");
}

/* pythonfmu3's logger (its instance environment is the shim's instance). */
static void relay(fmi3InstanceEnvironment env, fmi3Status status, fmi3String category, fmi3String message) {
    emit((Instance *)env, status, category, message);
}

static fmi3Status refuse(Instance *I, const char *fmt, ...) {
    char text[600];
    va_list ap;
    va_start(ap, fmt);
    vsnprintf(text, sizeof text, fmt, ap);
    va_end(ap);
    emit(I, fmi3Error, "logStatusError", text);
    return fmi3Error;
}

static Instance *instance_of(const void *handle) {
    Instance *I = guard_live(handle) ? (Instance *)handle : NULL;
    return I && I->kind == KIND_INSTANCE ? I : NULL;
}

static State *state_of(const void *handle) {
    State *S = guard_live(handle) ? (State *)handle : NULL;
    return S && S->kind == KIND_STATE ? S : NULL;
}

static const char *where(int state) {
    switch (state) {
    case INSTANTIATED: return "in Instantiated (before fmi3EnterInitializationMode)";
    case INITIALIZATION: return "in Initialization Mode";
    case EVENT: return "in Event Mode";
    case CONTINUOUS: return "in Continuous-Time Mode";
    case STEP: return "in Step Mode";
    case TERMINATED: return "in Terminated";
    default: return "after a call returned fmi3Fatal (then only fmi3FreeInstance is allowed)";
    }
}

/* The instance, allowed in the states `allowed`: else return the refusal. A handle the shim
 * did not hand out (NULL, freed, garbage) has no logger to tell: fmi3Error only. */
#define ENTER(fn, allowed) \
    Instance *I = instance_of(instance); \
    if (!I) return fmi3Error; \
    if (!(I->state & (allowed))) return refuse(I, "%s is not allowed %s", #fn, where(I->state))

/* ... and only for one interface. */
#define ENTER_ME(fn, allowed) \
    ENTER(fn, allowed); \
    if (!I->me) return refuse(I, "%s: Model Exchange only (this instance is a Co-Simulation one)", #fn)
#define ENTER_CS(fn, allowed) \
    ENTER(fn, allowed); \
    if (I->me) return refuse(I, "%s: Co-Simulation only (this instance is a Model Exchange one)", #fn)

static fmi3Status missing(Instance *I, const char *name) {
    return refuse(I, "libpythonfmu-export.so has no %s", name);
}
#define INNER(name, args) (p_##name ? p_##name args : missing(I, #name))

/* The library's status; the instance moves to `next` (0: stays) if the call succeeded. */
static fmi3Status after(Instance *I, fmi3Status status, int next) {
    if (status == fmi3Fatal) I->state = FATAL;
    else if (status <= fmi3Warning && next) I->state = next;
    return status;
}

static void free_inner_state(Instance *owner, fmi3FMUState inner) {
    if (p_fmi3FreeFMUState && inner) p_fmi3FreeFMUState(owner->inner, &inner);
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

/* A fresh FMU state into *out, or the one *out names overwritten (FMI: a non-NULL
 * *FMUState is a state to reuse). */
static fmi3Status keep_state(Instance *I, State *old, fmi3FMUState inner, int mode, int me, int stepped,
                             fmi3FMUState *out) {
    State *S = old ? old : calloc(1, sizeof *S);
    if (!S) {
        free_inner_state(I, inner);
        return refuse(I, "no memory for an FMU state");
    }
    if (old) {
        free_inner_state(old->owner, old->inner);
    } else {
        S->kind = KIND_STATE;
        S->owner = I;
        S->next = I->states;
        if (I->states) I->states->prev = S;
        I->states = S;
        guard_register(S);
        *out = S;
    }
    S->inner = inner;
    S->mode = mode;
    S->me = me;
    S->stepped = stepped;
    return fmi3OK;
}

/* ---- instantiate and free ----------------------------------------------------------------- */

typedef struct {
    fmi3InstanceEnvironment env;
    fmi3LogMessageCallback logMessage;
    fmi3Boolean loggingOn;
} LogTarget;

static void log_to_host(void *env, int error, const char *message) {
    const LogTarget *t = env;
    if (!t->logMessage || (!error && !t->loggingOn)) return;
    t->logMessage(t->env, error ? fmi3Error : fmi3OK, error ? "logStatusError" : "logAll", message);
}

/* Check what pythonfmu3's library does not (it crashes on a missing resource folder and a
 * NULL name, and takes any token), load Python and the library; 0 (after logging why) if
 * impossible. */
static int ready(LogTarget *target, const char *call, fmi3String name, fmi3String token, fmi3String resourcePath) {
    char why[PATH_MAX + 256];
    if (!name || !*name) {
        snprintf(why, sizeof why, "%s: instanceName must be a non-empty string", call);
        log_to_host(target, 1, why);
        return 0;
    }
    if (!fmuargs_token_ok("instantiationToken", token, why, sizeof why) ||
        !fmuargs_resource_path(resourcePath, why, sizeof why)) {
        log_to_host(target, 1, why);
        return 0;
    }
    void *lib = pyhost_load(log_to_host, target);
    if (!lib) return 0;
    if (!p_fmi3DoStep) resolve(lib);
    return 1;
}

/* The shim's instance around the library's (which gets the shim's logger and always logs:
 * the shim filters). NULL after logging why. */
static Instance *new_instance(LogTarget *target, fmi3String name, int me) {
    Instance *I = calloc(1, sizeof *I);
    char *copy = strdup(name);
    if (!I || !copy) {
        free(I);
        free(copy);
        log_to_host(target, 1, "fmi3Instantiate: no memory for an instance");
        return NULL;
    }
    I->kind = KIND_INSTANCE;
    I->state = INSTANTIATED;
    I->me = me;
    I->env = target->env;
    I->logMessage = target->logMessage;
    I->loggingOn = target->loggingOn != fmi3False;
    I->name = copy;
    return I;
}

static fmi3Instance publish(Instance *I) {
    if (!I->inner) {
        free(I->name);
        free(I);
        return NULL;
    }
    if (I->me) {
        if (p_fmi3GetNumberOfContinuousStates) p_fmi3GetNumberOfContinuousStates(I->inner, &I->n_states);
        if (p_fmi3GetNumberOfEventIndicators) p_fmi3GetNumberOfEventIndicators(I->inner, &I->n_indicators);
    }
    guard_register(I);
    return I;
}

const char *fmi3GetVersion(void) { return fmi3Version; }

fmi3Instance fmi3InstantiateModelExchange(fmi3String instanceName, fmi3String instantiationToken,
                                          fmi3String resourcePath, fmi3Boolean visible, fmi3Boolean loggingOn,
                                          fmi3InstanceEnvironment instanceEnvironment,
                                          fmi3LogMessageCallback logMessage) {
    LogTarget target = {instanceEnvironment, logMessage, loggingOn};
    if (!ready(&target, "fmi3InstantiateModelExchange", instanceName, instantiationToken, resourcePath) ||
        !p_fmi3InstantiateModelExchange)
        return NULL;
    Instance *I = new_instance(&target, instanceName, 1);
    if (!I) return NULL;
    I->inner = p_fmi3InstantiateModelExchange(I->name, instantiationToken, resourcePath, visible, fmi3True, I, relay);
    return publish(I);
}

fmi3Instance fmi3InstantiateCoSimulation(fmi3String instanceName, fmi3String instantiationToken,
                                         fmi3String resourcePath, fmi3Boolean visible, fmi3Boolean loggingOn,
                                         fmi3Boolean eventModeUsed, fmi3Boolean earlyReturnAllowed,
                                         const fmi3ValueReference requiredIntermediateVariables[],
                                         size_t nRequiredIntermediateVariables,
                                         fmi3InstanceEnvironment instanceEnvironment,
                                         fmi3LogMessageCallback logMessage,
                                         fmi3IntermediateUpdateCallback intermediateUpdate) {
    LogTarget target = {instanceEnvironment, logMessage, loggingOn};
    if (eventModeUsed) {
        log_to_host(&target, 1, "fmi3InstantiateCoSimulation: eventModeUsed = true, but this FMU has no event "
                                "mode in Co-Simulation (hasEventMode = false; its Model Exchange interface has events)");
        return NULL;
    }
    if (!ready(&target, "fmi3InstantiateCoSimulation", instanceName, instantiationToken, resourcePath) ||
        !p_fmi3InstantiateCoSimulation)
        return NULL;
    Instance *I = new_instance(&target, instanceName, 0);
    if (!I) return NULL;
    /* No intermediate update (providesIntermediateUpdate = false): the library would pass
     * the callback the shim's environment, and calls none. */
    (void)intermediateUpdate;
    I->inner = p_fmi3InstantiateCoSimulation(I->name, instantiationToken, resourcePath, visible, fmi3True,
                                             fmi3False, earlyReturnAllowed, requiredIntermediateVariables,
                                             nRequiredIntermediateVariables, I, relay, NULL);
    return publish(I);
}

fmi3Instance fmi3InstantiateScheduledExecution(fmi3String instanceName, fmi3String instantiationToken,
                                               fmi3String resourcePath, fmi3Boolean visible,
                                               fmi3Boolean loggingOn, fmi3InstanceEnvironment instanceEnvironment,
                                               fmi3LogMessageCallback logMessage,
                                               fmi3ClockUpdateCallback clockUpdate,
                                               fmi3LockPreemptionCallback lockPreemption,
                                               fmi3UnlockPreemptionCallback unlockPreemption) {
    /* pythonfmu3's library throws a C++ exception here, through C: the host would abort */
    LogTarget target = {instanceEnvironment, logMessage, loggingOn};
    log_to_host(&target, 1, "fmi3InstantiateScheduledExecution: this FMU has no Scheduled Execution interface "
                            "(Model Exchange and Co-Simulation only)");
    return NULL;
}

void fmi3FreeInstance(fmi3Instance instance) {
    Instance *I = instance_of(instance);
    if (!I) return; /* NULL, freed before, or not an instance: nothing to free */
    guard_forget(I); /* from here on every call with it is refused */
    while (I->states) drop_state(I->states);
    if (p_fmi3FreeInstance) p_fmi3FreeInstance(I->inner);
    I->kind = 0;
    free(I->name);
    I->name = NULL;
}

fmi3Status fmi3SetDebugLogging(fmi3Instance instance, fmi3Boolean loggingOn, size_t nCategories,
                               const fmi3String categories[]) {
    ENTER(fmi3SetDebugLogging, ALIVE);
    if (nCategories && !categories) return refuse(I, "fmi3SetDebugLogging: categories is NULL (nCategories = %zu)", nCategories);
    unsigned mask = 0;
    for (size_t i = 0; i < nCategories; i++) {
        size_t k = 0;
        if (!categories[i]) return refuse(I, "fmi3SetDebugLogging: categories[%zu] is NULL", i);
        while (k < N_CATEGORIES && strcmp(categories[i], CATEGORIES[k])) k++;
        if (k == N_CATEGORIES)
            return refuse(I, "fmi3SetDebugLogging: unknown log category '%s' (this FMU has logStatusWarning, "
                             "logStatusDiscard, logStatusError, logStatusFatal, logAll)", categories[i]);
        mask |= 1u << k;
    }
    I->loggingOn = loggingOn != fmi3False;
    I->categories = mask;
    return fmi3OK;
}

/* ---- the life cycle ------------------------------------------------------------------------- */

/* pythonfmu3 drops startTime: it is handed to the slave as fmi3SetTime in Initialization
 * Mode (the slave takes it as the time of the initial sample), so that a Model Exchange
 * run starting at t > 0 announces no time event in its past. */
fmi3Status fmi3EnterInitializationMode(fmi3Instance instance, fmi3Boolean toleranceDefined, fmi3Float64 tolerance,
                                       fmi3Float64 startTime, fmi3Boolean stopTimeDefined, fmi3Float64 stopTime) {
    ENTER(fmi3EnterInitializationMode, INSTANTIATED);
    if (!isfinite(startTime)) return refuse(I, "fmi3EnterInitializationMode: startTime = %g is not finite", startTime);
    fmi3Status status = after(I, INNER(fmi3EnterInitializationMode, (I->inner, toleranceDefined, tolerance, startTime,
                                                                     stopTimeDefined, stopTime)), INITIALIZATION);
    if (status > fmi3Warning) return status;
    I->start_time = startTime;
    I->stepped = 0;
    fmi3Status timed = after(I, INNER(fmi3SetTime, (I->inner, startTime)), 0);
    return timed > status ? timed : status;
}

fmi3Status fmi3ExitInitializationMode(fmi3Instance instance) {
    ENTER(fmi3ExitInitializationMode, INITIALIZATION);
    return after(I, INNER(fmi3ExitInitializationMode, (I->inner)), I->me ? EVENT : STEP);
}

fmi3Status fmi3EnterEventMode(fmi3Instance instance) {
    ENTER_ME(fmi3EnterEventMode, CONTINUOUS);
    return after(I, INNER(fmi3EnterEventMode, (I->inner)), EVENT);
}

fmi3Status fmi3Terminate(fmi3Instance instance) {
    ENTER(fmi3Terminate, EVENT | CONTINUOUS | STEP);
    return after(I, INNER(fmi3Terminate, (I->inner)), TERMINATED);
}

fmi3Status fmi3Reset(fmi3Instance instance) {
    ENTER(fmi3Reset, ALIVE);
    fmi3Status status = after(I, INNER(fmi3Reset, (I->inner)), INSTANTIATED);
    if (status <= fmi3Warning) I->stepped = 0;
    return status;
}

fmi3Status fmi3EnterStepMode(fmi3Instance instance) {
    ENTER(fmi3EnterStepMode, ALL);
    return refuse(I, "fmi3EnterStepMode: this FMU's Co-Simulation has no Event Mode (hasEventMode = false): an "
                     "instance is in Step Mode after fmi3ExitInitializationMode");
}

fmi3Status fmi3EnterConfigurationMode(fmi3Instance instance) {
    ENTER(fmi3EnterConfigurationMode, ALL);
    return refuse(I, "fmi3EnterConfigurationMode: this FMU has no structural parameters");
}

fmi3Status fmi3ExitConfigurationMode(fmi3Instance instance) {
    ENTER(fmi3ExitConfigurationMode, ALL);
    return refuse(I, "fmi3ExitConfigurationMode: not in Configuration Mode (this FMU has no structural parameters)");
}

/* ---- values ------------------------------------------------------------------------------- */

/* Every variable of this FMU is a scalar: one value per reference (pythonfmu3 wrote two values
 * for one reference, then the instance was broken). */
#define CHECK_VALUES(name) \
    if (nValues != nValueReferences) \
        return refuse(I, #name ": %zu values for %zu value references (every variable is a scalar)", nValues, \
                      nValueReferences); \
    if (nValueReferences && (!valueReferences || !values)) \
        return refuse(I, #name ": %s is NULL (nValueReferences = %zu)", valueReferences ? "values" : "valueReferences", \
                      nValueReferences)

#define GETTER(name, type) \
    fmi3Status name(fmi3Instance instance, const fmi3ValueReference valueReferences[], size_t nValueReferences, \
                    type values[], size_t nValues) { \
        ENTER(name, GETTERS); \
        CHECK_VALUES(name); \
        if (!nValueReferences) return fmi3OK; \
        return after(I, INNER(name, (I->inner, valueReferences, nValueReferences, values, nValues)), 0); \
    }
#define SETTER(name, type) \
    fmi3Status name(fmi3Instance instance, const fmi3ValueReference valueReferences[], size_t nValueReferences, \
                    const type values[], size_t nValues) { \
        ENTER(name, SETTERS); \
        CHECK_VALUES(name); \
        if (!nValueReferences) return fmi3OK; \
        return after(I, INNER(name, (I->inner, valueReferences, nValueReferences, values, nValues)), 0); \
    }
SUPPORTED_GETTERS(GETTER)
SUPPORTED_SETTERS(SETTER)

fmi3Status fmi3SetString(fmi3Instance instance, const fmi3ValueReference valueReferences[], size_t nValueReferences,
                         const fmi3String values[], size_t nValues) {
    ENTER(fmi3SetString, SETTERS);
    CHECK_VALUES(fmi3SetString);
    for (size_t i = 0; i < nValueReferences; i++)
        if (!values[i]) return refuse(I, "fmi3SetString: values[%zu] is NULL (valueReference %u)", i, valueReferences[i]);
    if (!nValueReferences) return fmi3OK;
    return after(I, INNER(fmi3SetString, (I->inner, valueReferences, nValueReferences, values, nValues)), 0);
}

/* The types this FMU has no variable of (pythonfmu3's library aborts on them). */
#define ABSENT(name, type, label, allowed, constness) \
    fmi3Status name(fmi3Instance instance, const fmi3ValueReference valueReferences[], size_t nValueReferences, \
                    constness type values[], size_t nValues) { \
        ENTER(name, allowed); \
        CHECK_VALUES(name); \
        if (!nValueReferences) return fmi3OK; \
        return refuse(I, #name ": this FMU has no " label " variables (valueReference %u)", valueReferences[0]); \
    }
ABSENT(fmi3GetFloat32, fmi3Float32, "Float32", GETTERS, )
ABSENT(fmi3GetInt8, fmi3Int8, "Int8", GETTERS, )
ABSENT(fmi3GetUInt8, fmi3UInt8, "UInt8", GETTERS, )
ABSENT(fmi3GetInt16, fmi3Int16, "Int16", GETTERS, )
ABSENT(fmi3GetUInt16, fmi3UInt16, "UInt16", GETTERS, )
ABSENT(fmi3GetUInt32, fmi3UInt32, "UInt32", GETTERS, )
ABSENT(fmi3SetFloat32, fmi3Float32, "Float32", SETTERS, const)
ABSENT(fmi3SetInt8, fmi3Int8, "Int8", SETTERS, const)
ABSENT(fmi3SetUInt8, fmi3UInt8, "UInt8", SETTERS, const)
ABSENT(fmi3SetInt16, fmi3Int16, "Int16", SETTERS, const)
ABSENT(fmi3SetUInt16, fmi3UInt16, "UInt16", SETTERS, const)
ABSENT(fmi3SetUInt32, fmi3UInt32, "UInt32", SETTERS, const)

fmi3Status fmi3GetBinary(fmi3Instance instance, const fmi3ValueReference valueReferences[], size_t nValueReferences,
                         size_t valueSizes[], fmi3Binary values[], size_t nValues) {
    ENTER(fmi3GetBinary, GETTERS);
    CHECK_VALUES(fmi3GetBinary);
    if (!nValueReferences) return fmi3OK;
    return refuse(I, "fmi3GetBinary: this FMU has no Binary variables (valueReference %u)", valueReferences[0]);
}

fmi3Status fmi3SetBinary(fmi3Instance instance, const fmi3ValueReference valueReferences[], size_t nValueReferences,
                         const size_t valueSizes[], const fmi3Binary values[], size_t nValues) {
    ENTER(fmi3SetBinary, SETTERS);
    CHECK_VALUES(fmi3SetBinary);
    if (!nValueReferences) return fmi3OK;
    return refuse(I, "fmi3SetBinary: this FMU has no Binary variables (valueReference %u)", valueReferences[0]);
}

/* ---- what this FMU does not provide ----------------------------------------------------------- */

#define NO_CLOCKS "this FMU has no clocks"
#define UNPROVIDED(name, params, why) \
    fmi3Status name params { \
        ENTER(name, ALL); \
        return refuse(I, #name ": %s", why); \
    }
UNPROVIDED(fmi3GetClock, (fmi3Instance instance, const fmi3ValueReference valueReferences[], size_t nValueReferences,
                          fmi3Clock values[]), NO_CLOCKS)
UNPROVIDED(fmi3SetClock, (fmi3Instance instance, const fmi3ValueReference valueReferences[], size_t nValueReferences,
                          const fmi3Clock values[]), NO_CLOCKS)
UNPROVIDED(fmi3GetIntervalDecimal, (fmi3Instance instance, const fmi3ValueReference valueReferences[],
                                    size_t nValueReferences, fmi3Float64 intervals[],
                                    fmi3IntervalQualifier qualifiers[]), NO_CLOCKS)
UNPROVIDED(fmi3GetIntervalFraction, (fmi3Instance instance, const fmi3ValueReference valueReferences[],
                                     size_t nValueReferences, fmi3UInt64 counters[], fmi3UInt64 resolutions[],
                                     fmi3IntervalQualifier qualifiers[]), NO_CLOCKS)
UNPROVIDED(fmi3GetShiftDecimal, (fmi3Instance instance, const fmi3ValueReference valueReferences[],
                                 size_t nValueReferences, fmi3Float64 shifts[]), NO_CLOCKS)
UNPROVIDED(fmi3GetShiftFraction, (fmi3Instance instance, const fmi3ValueReference valueReferences[],
                                  size_t nValueReferences, fmi3UInt64 counters[], fmi3UInt64 resolutions[]), NO_CLOCKS)
UNPROVIDED(fmi3SetIntervalDecimal, (fmi3Instance instance, const fmi3ValueReference valueReferences[],
                                    size_t nValueReferences, const fmi3Float64 intervals[]), NO_CLOCKS)
UNPROVIDED(fmi3SetIntervalFraction, (fmi3Instance instance, const fmi3ValueReference valueReferences[],
                                     size_t nValueReferences, const fmi3UInt64 counters[],
                                     const fmi3UInt64 resolutions[]), NO_CLOCKS)
UNPROVIDED(fmi3SetShiftDecimal, (fmi3Instance instance, const fmi3ValueReference valueReferences[],
                                 size_t nValueReferences, const fmi3Float64 shifts[]), NO_CLOCKS)
UNPROVIDED(fmi3SetShiftFraction, (fmi3Instance instance, const fmi3ValueReference valueReferences[],
                                  size_t nValueReferences, const fmi3UInt64 counters[],
                                  const fmi3UInt64 resolutions[]), NO_CLOCKS)
UNPROVIDED(fmi3EvaluateDiscreteStates, (fmi3Instance instance), "not provided (providesEvaluateDiscreteStates = false)")
UNPROVIDED(fmi3ActivateModelPartition, (fmi3Instance instance, fmi3ValueReference clockReference,
                                        fmi3Float64 activationTime), "this FMU has no Scheduled Execution interface")
UNPROVIDED(fmi3GetNumberOfVariableDependencies, (fmi3Instance instance, fmi3ValueReference valueReference,
                                                 size_t *nDependencies),
           "not provided (the modelDescription's ModelStructure lists the dependencies)")
UNPROVIDED(fmi3GetVariableDependencies, (fmi3Instance instance, fmi3ValueReference dependent,
                                         size_t elementIndicesOfDependent[], fmi3ValueReference independents[],
                                         size_t elementIndicesOfIndependents[], fmi3DependencyKind dependencyKinds[],
                                         size_t nDependencies),
           "not provided (the modelDescription's ModelStructure lists the dependencies)")
UNPROVIDED(fmi3GetDirectionalDerivative, (fmi3Instance instance, const fmi3ValueReference unknowns[],
                                          size_t nUnknowns, const fmi3ValueReference knowns[], size_t nKnowns,
                                          const fmi3Float64 seed[], size_t nSeed, fmi3Float64 sensitivity[],
                                          size_t nSensitivity), "not provided (providesDirectionalDerivatives = false)")
UNPROVIDED(fmi3GetAdjointDerivative, (fmi3Instance instance, const fmi3ValueReference unknowns[], size_t nUnknowns,
                                      const fmi3ValueReference knowns[], size_t nKnowns, const fmi3Float64 seed[],
                                      size_t nSeed, fmi3Float64 sensitivity[], size_t nSensitivity),
           "not provided (providesAdjointDerivatives = false)")
UNPROVIDED(fmi3GetOutputDerivatives, (fmi3Instance instance, const fmi3ValueReference valueReferences[],
                                      size_t nValueReferences, const fmi3Int32 orders[], fmi3Float64 values[],
                                      size_t nValues), "not provided (maxOutputDerivativeOrder = 0)")

/* ---- FMU states ----------------------------------------------------------------------------- */

fmi3Status fmi3GetFMUState(fmi3Instance instance, fmi3FMUState *FMUState) {
    ENTER(fmi3GetFMUState, ALIVE);
    if (!FMUState) return refuse(I, "fmi3GetFMUState: FMUState is NULL");
    State *old = NULL;
    if (*FMUState && !(old = state_of(*FMUState)))
        return refuse(I, "fmi3GetFMUState: *FMUState is not an FMU state of this FMU (NULL asks for a new one)");
    fmi3FMUState inner = NULL;
    fmi3Status status = after(I, INNER(fmi3GetFMUState, (I->inner, &inner)), 0);
    if (status > fmi3Warning) return status;
    fmi3Status kept = keep_state(I, old, inner, I->state, I->me, I->stepped, FMUState);
    return kept > status ? kept : status;
}

fmi3Status fmi3SetFMUState(fmi3Instance instance, fmi3FMUState FMUState) {
    ENTER(fmi3SetFMUState, ALIVE);
    State *S = state_of(FMUState);
    if (!S)
        return refuse(I, "fmi3SetFMUState: FMUState is not an FMU state of this FMU (NULL, freed, or never "
                         "returned by fmi3GetFMUState or fmi3DeserializeFMUState)");
    if (S->me != I->me)
        return refuse(I, "fmi3SetFMUState: a state of a %s instance cannot be set into a %s one",
                      S->me ? "Model Exchange" : "Co-Simulation", I->me ? "Model Exchange" : "Co-Simulation");
    fmi3Status status = after(I, INNER(fmi3SetFMUState, (I->inner, S->inner)), S->mode);
    if (status <= fmi3Warning) I->stepped = S->stepped;
    return status;
}

fmi3Status fmi3FreeFMUState(fmi3Instance instance, fmi3FMUState *FMUState) {
    ENTER(fmi3FreeFMUState, ALIVE);
    if (!FMUState) return refuse(I, "fmi3FreeFMUState: FMUState is NULL");
    if (!*FMUState) return fmi3OK; /* FMI: nothing to free */
    State *S = state_of(*FMUState);
    if (!S) return refuse(I, "fmi3FreeFMUState: *FMUState is not a live FMU state of this FMU (freed twice?)");
    drop_state(S);
    *FMUState = NULL;
    return fmi3OK;
}

static size_t payload_size(Instance *I, State *S, fmi3Status *status) {
    size_t n = 0;
    *status = after(I, INNER(fmi3SerializedFMUStateSize, (I->inner, S->inner, &n)), 0);
    return *status <= fmi3Warning ? n : 0;
}

fmi3Status fmi3SerializedFMUStateSize(fmi3Instance instance, fmi3FMUState FMUState, size_t *size) {
    if (size) *size = 0;
    ENTER(fmi3SerializedFMUStateSize, ALIVE);
    if (!size) return refuse(I, "fmi3SerializedFMUStateSize: size is NULL");
    State *S = state_of(FMUState);
    if (!S) return refuse(I, "fmi3SerializedFMUStateSize: FMUState is not a live FMU state of this FMU");
    fmi3Status status;
    size_t n = payload_size(I, S, &status);
    if (status <= fmi3Warning) *size = n + GUARD_FRAME;
    return status;
}

fmi3Status fmi3SerializeFMUState(fmi3Instance instance, fmi3FMUState FMUState, fmi3Byte serializedState[],
                                 size_t size) {
    ENTER(fmi3SerializeFMUState, ALIVE);
    State *S = state_of(FMUState);
    if (!S) return refuse(I, "fmi3SerializeFMUState: FMUState is not a live FMU state of this FMU");
    if (!serializedState) return refuse(I, "fmi3SerializeFMUState: serializedState is NULL");
    fmi3Status status;
    size_t n = payload_size(I, S, &status);
    if (status > fmi3Warning) return status;
    if (size < n + GUARD_FRAME)
        return refuse(I, "fmi3SerializeFMUState: size = %zu bytes, the state needs %zu (fmi3SerializedFMUStateSize)",
                      size, n + GUARD_FRAME);
    status = after(I, INNER(fmi3SerializeFMUState, (I->inner, S->inner, serializedState + GUARD_FRAME, n)), 0);
    if (status <= fmi3Warning)
        guard_frame(serializedState, 3,
                    (unsigned)S->mode | (S->me ? FRAME_ME : 0) | (S->stepped ? FRAME_STEPPED : 0),
                    serializedState + GUARD_FRAME, n);
    return status;
}

fmi3Status fmi3DeserializeFMUState(fmi3Instance instance, const fmi3Byte serializedState[], size_t size,
                                   fmi3FMUState *FMUState) {
    ENTER(fmi3DeserializeFMUState, ALIVE);
    if (!serializedState) return refuse(I, "fmi3DeserializeFMUState: serializedState is NULL");
    if (!FMUState) return refuse(I, "fmi3DeserializeFMUState: FMUState is NULL");
    State *old = NULL;
    if (*FMUState && !(old = state_of(*FMUState)))
        return refuse(I, "fmi3DeserializeFMUState: *FMUState is not an FMU state of this FMU (NULL asks for a new one)");
    char why[256];
    unsigned frame = 0;
    size_t n = 0;
    if (!guard_unframe(serializedState, size, 3, &frame, &n, why, sizeof why))
        return refuse(I, "fmi3DeserializeFMUState: %s", why);
    int mode = (int)(frame & 0xFF), me = (frame & FRAME_ME) != 0;
    int valid = me ? INSTANTIATED | INITIALIZATION | EVENT | CONTINUOUS | TERMINATED
                   : INSTANTIATED | INITIALIZATION | STEP | TERMINATED;
    if (!(mode & valid) || (mode & (mode - 1)) || (frame & ~(0xFFu | FRAME_ME | FRAME_STEPPED)))
        return refuse(I, "fmi3DeserializeFMUState: the serialized FMU state names no state of the FMI state machine");
    if (me != I->me)
        return refuse(I, "fmi3DeserializeFMUState: a state of a %s instance cannot be used by a %s one",
                      me ? "Model Exchange" : "Co-Simulation", I->me ? "Model Exchange" : "Co-Simulation");
    fmi3FMUState inner = NULL;
    fmi3Status status = after(I, INNER(fmi3DeserializeFMUState, (I->inner, serializedState + GUARD_FRAME, n, &inner)), 0);
    if (status > fmi3Warning) return status;
    fmi3Status kept = keep_state(I, old, inner, mode, me, (frame & FRAME_STEPPED) != 0, FMUState);
    return kept > status ? kept : status;
}

/* ---- Co-Simulation ------------------------------------------------------------------------- */

fmi3Status fmi3DoStep(fmi3Instance instance, fmi3Float64 currentCommunicationPoint,
                      fmi3Float64 communicationStepSize, fmi3Boolean noSetFMUStatePriorToCurrentPoint,
                      fmi3Boolean *eventHandlingNeeded, fmi3Boolean *terminateSimulation, fmi3Boolean *earlyReturn,
                      fmi3Float64 *lastSuccessfulTime) {
    if (eventHandlingNeeded) *eventHandlingNeeded = fmi3False;
    if (terminateSimulation) *terminateSimulation = fmi3False;
    if (earlyReturn) *earlyReturn = fmi3False;
    if (lastSuccessfulTime) *lastSuccessfulTime = currentCommunicationPoint;
    ENTER_CS(fmi3DoStep, STEP);
    if (!eventHandlingNeeded || !terminateSimulation || !earlyReturn || !lastSuccessfulTime)
        return refuse(I, "fmi3DoStep: %s is NULL", !eventHandlingNeeded ? "eventHandlingNeeded"
                                                   : !terminateSimulation ? "terminateSimulation"
                                                   : !earlyReturn         ? "earlyReturn"
                                                                          : "lastSuccessfulTime");
    /* The first step starts at fmi3EnterInitializationMode's startTime (pythonfmu3 does not
     * pass it to the slave, which would take any first point as the start). */
    double t0 = I->start_time;
    if (!I->stepped && isfinite(currentCommunicationPoint) &&
        fabs(currentCommunicationPoint - t0) > TIME_TOLERANCE * fmax(1.0, fabs(t0)))
        return refuse(I, "fmi3DoStep: currentCommunicationPoint = %.17g is not the startTime = %.17g given to "
                         "fmi3EnterInitializationMode (the first step starts there)", currentCommunicationPoint, t0);
    fmi3Status status = after(I, INNER(fmi3DoStep, (I->inner, currentCommunicationPoint, communicationStepSize,
                                                    noSetFMUStatePriorToCurrentPoint, eventHandlingNeeded,
                                                    terminateSimulation, earlyReturn, lastSuccessfulTime)), 0);
    if (status == fmi3OK) I->stepped = 1;
    return status;
}

/* ---- Model Exchange ------------------------------------------------------------------------- */

fmi3Status fmi3EnterContinuousTimeMode(fmi3Instance instance) {
    ENTER_ME(fmi3EnterContinuousTimeMode, EVENT);
    return after(I, INNER(fmi3EnterContinuousTimeMode, (I->inner)), CONTINUOUS);
}

fmi3Status fmi3SetTime(fmi3Instance instance, fmi3Float64 time) {
    ENTER_ME(fmi3SetTime, EVENT | CONTINUOUS);
    return after(I, INNER(fmi3SetTime, (I->inner, time)), 0);
}

fmi3Status fmi3UpdateDiscreteStates(fmi3Instance instance, fmi3Boolean *discreteStatesNeedUpdate,
                                    fmi3Boolean *terminateSimulation,
                                    fmi3Boolean *nominalsOfContinuousStatesChanged,
                                    fmi3Boolean *valuesOfContinuousStatesChanged, fmi3Boolean *nextEventTimeDefined,
                                    fmi3Float64 *nextEventTime) {
    if (discreteStatesNeedUpdate) *discreteStatesNeedUpdate = fmi3False;
    if (terminateSimulation) *terminateSimulation = fmi3False;
    if (nominalsOfContinuousStatesChanged) *nominalsOfContinuousStatesChanged = fmi3False;
    if (valuesOfContinuousStatesChanged) *valuesOfContinuousStatesChanged = fmi3False;
    if (nextEventTimeDefined) *nextEventTimeDefined = fmi3False;
    if (nextEventTime) *nextEventTime = 0.0;
    ENTER_ME(fmi3UpdateDiscreteStates, EVENT);
    if (!discreteStatesNeedUpdate || !terminateSimulation || !nominalsOfContinuousStatesChanged ||
        !valuesOfContinuousStatesChanged || !nextEventTimeDefined || !nextEventTime)
        return refuse(I, "fmi3UpdateDiscreteStates: an output argument is NULL");
    return after(I, INNER(fmi3UpdateDiscreteStates, (I->inner, discreteStatesNeedUpdate, terminateSimulation,
                                                     nominalsOfContinuousStatesChanged,
                                                     valuesOfContinuousStatesChanged, nextEventTimeDefined,
                                                     nextEventTime)), 0);
}

/* pythonfmu3's library does not tell the slave of a completed integrator step; the slave
 * needs it (Model Exchange's running peaks are taken at the points the host accepted), so
 * the shim says it through fmi3SetFloat64 of a value reference that no variable has
 * (variables.ACCEPTED_POINT_VR, passed with -D by fmu_src/shim.py). */
#ifndef ACCEPTED_POINT_VR
#error "compile through fmu_src/shim.py, which defines ACCEPTED_POINT_VR"
#endif

fmi3Status fmi3CompletedIntegratorStep(fmi3Instance instance, fmi3Boolean noSetFMUStatePriorToCurrentPoint,
                                       fmi3Boolean *enterEventMode, fmi3Boolean *terminateSimulation) {
    if (enterEventMode) *enterEventMode = fmi3False;
    if (terminateSimulation) *terminateSimulation = fmi3False;
    ENTER_ME(fmi3CompletedIntegratorStep, CONTINUOUS);
    if (!enterEventMode || !terminateSimulation)
        return refuse(I, "fmi3CompletedIntegratorStep: %s is NULL", enterEventMode ? "terminateSimulation" : "enterEventMode");
    const fmi3ValueReference accepted = ACCEPTED_POINT_VR;
    const fmi3Float64 unused = 0.0;
    fmi3Status status = after(I, INNER(fmi3SetFloat64, (I->inner, &accepted, 1, &unused, 1)), 0);
    if (status > fmi3Warning) return status;
    return after(I, INNER(fmi3CompletedIntegratorStep, (I->inner, noSetFMUStatePriorToCurrentPoint, enterEventMode,
                                                        terminateSimulation)), 0);
}

/* The continuous-state arrays: exactly n_states values (n_indicators for the indicators). */
#define ME_ARRAY(name, type, allowed, count, what) \
    fmi3Status name(fmi3Instance instance, type x[], size_t n) { \
        ENTER_ME(name, allowed); \
        if (n != I->count) return refuse(I, #name ": %zu values, this FMU has %zu " what, n, I->count); \
        if (n && !x) return refuse(I, #name ": the array is NULL (%zu values)", n); \
        return after(I, INNER(name, (I->inner, x, n)), 0); \
    }
/* The slave has states and derivatives once its parameters are fixed (after
 * fmi3ExitInitializationMode), until fmi3Terminate. */
ME_ARRAY(fmi3GetContinuousStateDerivatives, fmi3Float64, EVENT | CONTINUOUS, n_states, "continuous states")
ME_ARRAY(fmi3GetContinuousStates, fmi3Float64, EVENT | CONTINUOUS, n_states, "continuous states")
ME_ARRAY(fmi3SetContinuousStates, const fmi3Float64, CONTINUOUS, n_states, "continuous states")
ME_ARRAY(fmi3GetNominalsOfContinuousStates, fmi3Float64, INITIALIZATION | EVENT | CONTINUOUS | TERMINATED, n_states,
         "continuous states")
ME_ARRAY(fmi3GetEventIndicators, fmi3Float64, INITIALIZATION | EVENT | CONTINUOUS | TERMINATED, n_indicators,
         "event indicators")

fmi3Status fmi3GetNumberOfContinuousStates(fmi3Instance instance, size_t *nContinuousStates) {
    if (nContinuousStates) *nContinuousStates = 0;
    ENTER(fmi3GetNumberOfContinuousStates, ALIVE);
    if (!nContinuousStates) return refuse(I, "fmi3GetNumberOfContinuousStates: nContinuousStates is NULL");
    return after(I, INNER(fmi3GetNumberOfContinuousStates, (I->inner, nContinuousStates)), 0);
}

fmi3Status fmi3GetNumberOfEventIndicators(fmi3Instance instance, size_t *nEventIndicators) {
    if (nEventIndicators) *nEventIndicators = 0;
    ENTER(fmi3GetNumberOfEventIndicators, ALIVE);
    if (!nEventIndicators) return refuse(I, "fmi3GetNumberOfEventIndicators: nEventIndicators is NULL");
    return after(I, INNER(fmi3GetNumberOfEventIndicators, (I->inner, nEventIndicators)), 0);
}
