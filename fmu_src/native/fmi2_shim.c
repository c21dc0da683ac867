/* The FMU's FMI 2.0 binary: a thin shim over pythonfmu's library (libpythonfmu-export.so).
 *
 * fmi2Instantiate makes sure a Python interpreter runs in the process (pyhost.c), loads
 * pythonfmu's library beside this one and forwards every FMI call to it unchanged, so the
 * FMU loads in any FMI host, Python or not, without LD_PRELOAD or environment variables.
 * Calls with output arguments write every output first, whatever the host pre-set; the
 * library then overwrites what it computes. Generated once from fmi2FunctionTypes.h
 * (fmpy's copy of the standard headers), then written by hand where a call is special. */
#define _GNU_SOURCE
#include <dlfcn.h>
#include <pthread.h>
#include <stddef.h>
#include <stdlib.h>
#include <string.h>

#include <limits.h>

#include "fmi2Functions.h"
#include "fmuargs.h"
#include "pyhost.h"

/* Calls forwarded as they are: X(name, parameters, arguments). */
#define FORWARDED(X) \
    X(fmi2SetDebugLogging, (fmi2Component c, fmi2Boolean loggingOn, size_t nCategories, const fmi2String categories[]), (c, loggingOn, nCategories, categories)) \
    X(fmi2SetupExperiment, (fmi2Component c, fmi2Boolean toleranceDefined, fmi2Real tolerance, fmi2Real startTime, fmi2Boolean stopTimeDefined, fmi2Real stopTime), (c, toleranceDefined, tolerance, startTime, stopTimeDefined, stopTime)) \
    X(fmi2EnterInitializationMode, (fmi2Component c), (c)) \
    X(fmi2ExitInitializationMode, (fmi2Component c), (c)) \
    X(fmi2Terminate, (fmi2Component c), (c)) \
    X(fmi2Reset, (fmi2Component c), (c)) \
    X(fmi2GetFMUstate, (fmi2Component c, fmi2FMUstate* FMUstate), (c, FMUstate)) \
    X(fmi2SetFMUstate, (fmi2Component c, fmi2FMUstate FMUstate), (c, FMUstate)) \
    X(fmi2FreeFMUstate, (fmi2Component c, fmi2FMUstate* FMUstate), (c, FMUstate)) \
    X(fmi2SerializedFMUstateSize, (fmi2Component c, fmi2FMUstate FMUstate, size_t* size), (c, FMUstate, size)) \
    X(fmi2SerializeFMUstate, (fmi2Component c, fmi2FMUstate FMUstate, fmi2Byte serializedState[], size_t size), (c, FMUstate, serializedState, size)) \
    X(fmi2DeSerializeFMUstate, (fmi2Component c, const fmi2Byte serializedState[], size_t size, fmi2FMUstate* FMUstate), (c, serializedState, size, FMUstate)) \
    X(fmi2GetDirectionalDerivative, (fmi2Component c, const fmi2ValueReference vUnknown_ref[], size_t nUnknown, const fmi2ValueReference vKnown_ref[], size_t nKnown, const fmi2Real dvKnown[], fmi2Real dvUnknown[]), (c, vUnknown_ref, nUnknown, vKnown_ref, nKnown, dvKnown, dvUnknown)) \
    X(fmi2EnterEventMode, (fmi2Component c), (c)) \
    X(fmi2EnterContinuousTimeMode, (fmi2Component c), (c)) \
    X(fmi2SetTime, (fmi2Component c, fmi2Real time), (c, time)) \
    X(fmi2SetContinuousStates, (fmi2Component c, const fmi2Real x[], size_t nx), (c, x, nx)) \
    X(fmi2GetDerivatives, (fmi2Component c, fmi2Real derivatives[], size_t nx), (c, derivatives, nx)) \
    X(fmi2GetEventIndicators, (fmi2Component c, fmi2Real eventIndicators[], size_t ni), (c, eventIndicators, ni)) \
    X(fmi2GetContinuousStates, (fmi2Component c, fmi2Real x[], size_t nx), (c, x, nx)) \
    X(fmi2GetNominalsOfContinuousStates, (fmi2Component c, fmi2Real x_nominal[], size_t nx), (c, x_nominal, nx)) \
    X(fmi2SetRealInputDerivatives, (fmi2Component c, const fmi2ValueReference vr[], size_t nvr, const fmi2Integer order[], const fmi2Real value[]), (c, vr, nvr, order, value)) \
    X(fmi2GetRealOutputDerivatives, (fmi2Component c, const fmi2ValueReference vr[], size_t nvr, const fmi2Integer order[], fmi2Real value[]), (c, vr, nvr, order, value)) \
    X(fmi2DoStep, (fmi2Component c, fmi2Real currentCommunicationPoint, fmi2Real communicationStepSize, fmi2Boolean noSetFMUStatePriorToCurrentPoint), (c, currentCommunicationPoint, communicationStepSize, noSetFMUStatePriorToCurrentPoint)) \
    X(fmi2CancelStep, (fmi2Component c), (c))

/* Value accessors: checked before they are forwarded (pythonfmu's library dereferences a
 * NULL array). */
#define VALUE_ACCESS(X) \
    X(fmi2GetReal, (fmi2Component c, const fmi2ValueReference vr[], size_t nvr, fmi2Real value[]), (c, vr, nvr, value)) \
    X(fmi2GetInteger, (fmi2Component c, const fmi2ValueReference vr[], size_t nvr, fmi2Integer value[]), (c, vr, nvr, value)) \
    X(fmi2GetBoolean, (fmi2Component c, const fmi2ValueReference vr[], size_t nvr, fmi2Boolean value[]), (c, vr, nvr, value)) \
    X(fmi2GetString, (fmi2Component c, const fmi2ValueReference vr[], size_t nvr, fmi2String value[]), (c, vr, nvr, value)) \
    X(fmi2SetReal, (fmi2Component c, const fmi2ValueReference vr[], size_t nvr, const fmi2Real value[]), (c, vr, nvr, value)) \
    X(fmi2SetInteger, (fmi2Component c, const fmi2ValueReference vr[], size_t nvr, const fmi2Integer value[]), (c, vr, nvr, value)) \
    X(fmi2SetBoolean, (fmi2Component c, const fmi2ValueReference vr[], size_t nvr, const fmi2Boolean value[]), (c, vr, nvr, value)) \
    X(fmi2SetString, (fmi2Component c, const fmi2ValueReference vr[], size_t nvr, const fmi2String value[]), (c, vr, nvr, value))

#define POINTER(name, params, args) static name##TYPE *p_##name;
FORWARDED(POINTER)
VALUE_ACCESS(POINTER)
static fmi2InstantiateTYPE *p_fmi2Instantiate;
static fmi2FreeInstanceTYPE *p_fmi2FreeInstance;
static fmi2NewDiscreteStatesTYPE *p_fmi2NewDiscreteStates;
static fmi2CompletedIntegratorStepTYPE *p_fmi2CompletedIntegratorStep;
static fmi2GetStatusTYPE *p_fmi2GetStatus;
static fmi2GetRealStatusTYPE *p_fmi2GetRealStatus;
static fmi2GetIntegerStatusTYPE *p_fmi2GetIntegerStatus;
static fmi2GetBooleanStatusTYPE *p_fmi2GetBooleanStatus;
static fmi2GetStringStatusTYPE *p_fmi2GetStringStatus;

static void resolve(void *lib) {
#define RESOLVE(name, params, args) p_##name = (name##TYPE *)dlsym(lib, #name);
    FORWARDED(RESOLVE)
    VALUE_ACCESS(RESOLVE)
    RESOLVE(fmi2Instantiate, , )
    RESOLVE(fmi2FreeInstance, , )
    RESOLVE(fmi2NewDiscreteStates, , )
    RESOLVE(fmi2CompletedIntegratorStep, , )
    RESOLVE(fmi2GetStatus, , )
    RESOLVE(fmi2GetRealStatus, , )
    RESOLVE(fmi2GetIntegerStatus, , )
    RESOLVE(fmi2GetBooleanStatus, , )
    RESOLVE(fmi2GetStringStatus, , )
}

/* A call into an instance that fmi2Instantiate never returned is the host's error. */
#define FORWARD(name, params, args) \
    fmi2Status name params { return p_##name ? p_##name args : fmi2Error; }
FORWARDED(FORWARD)

/* ... and a missing array is the host's error too. */
#define CHECKED(name, params, args) \
    fmi2Status name params { \
        if (!p_##name || (nvr && (!vr || !value))) return fmi2Error; \
        return p_##name args; \
    }
VALUE_ACCESS(CHECKED)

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

/* What pythonfmu's library gets as the host's callbacks: a copy whose logger relays to the
 * host's with a valid instance name and category (pythonfmu 0.7 passes category NULL with
 * its fatal status; hosts build strings from it) and the library's text as the argument of
 * "%s", never as the format (the text carries user data: a road_file path with a '%').
 * One per instance, freed at fmi2FreeInstance. */
typedef struct Relay {
    fmi2CallbackFunctions seen;  /* handed to the library: componentEnvironment = this */
    fmi2CallbackFunctions host;
    char *name;
    fmi2Component component;
    struct Relay *next;
} Relay;

static pthread_mutex_t relays_lock = PTHREAD_MUTEX_INITIALIZER;
static Relay *relays;

/* The category of the modelDescription's LogCategories that a status belongs to. */
static fmi2String category_of(fmi2Status status) {
    switch (status) {
    case fmi2Warning: return "logStatusWarning";
    case fmi2Discard: return "logStatusDiscard";
    case fmi2Error: return "logStatusError";
    case fmi2Fatal: return "logStatusFatal";
    default: return "logAll";
    }
}

static void relay_log(fmi2ComponentEnvironment env, fmi2String name, fmi2Status status, fmi2String category,
                      fmi2String message, ...) {
    const Relay *r = env;
    if (!r || !r->host.logger) return;
    /* The library formats nothing: the message is its text (any varargs are ignored). */
    r->host.logger(r->host.componentEnvironment, name && *name ? name : r->name, status,
                   category && *category ? category : category_of(status), "%s", message ? message : "");
}

static void relay_step_finished(fmi2ComponentEnvironment env, fmi2Status status) {
    const Relay *r = env;
    if (r && r->host.stepFinished) r->host.stepFinished(r->host.componentEnvironment, status);
}

static Relay *relay_new(const fmi2CallbackFunctions *functions, fmi2String instanceName) {
    Relay *r = calloc(1, sizeof *r);
    if (!r) return NULL;
    r->name = strdup(instanceName ? instanceName : "");
    if (!r->name) {
        free(r);
        return NULL;
    }
    r->host = *functions;
    r->seen = *functions;
    r->seen.logger = relay_log;
    r->seen.stepFinished = functions->stepFinished ? relay_step_finished : NULL;
    r->seen.componentEnvironment = r;
    return r;
}

static void relay_free(Relay *r) {
    if (!r) return;
    free(r->name);
    free(r);
}

/* Keep r while c lives (r NULL: release c's). */
static void relay_keep(fmi2Component c, Relay *r) {
    Relay *gone = NULL;
    pthread_mutex_lock(&relays_lock);
    if (r) {
        r->component = c;
        r->next = relays;
        relays = r;
    } else {
        for (Relay **p = &relays; *p; p = &(*p)->next)
            if ((*p)->component == c) {
                gone = *p;
                *p = gone->next;
                break;
            }
    }
    pthread_mutex_unlock(&relays_lock);
    relay_free(gone);
}

const char *fmi2GetTypesPlatform(void) { return fmi2TypesPlatform; }
const char *fmi2GetVersion(void) { return fmi2Version; }

fmi2Component fmi2Instantiate(fmi2String instanceName, fmi2Type fmuType, fmi2String fmuGUID,
                              fmi2String fmuResourceLocation, const fmi2CallbackFunctions *functions,
                              fmi2Boolean visible, fmi2Boolean loggingOn) {
    LogTarget target = {functions, instanceName, loggingOn};
    /* What pythonfmu's library does not check (it crashes on a NULL or unusual resource
     * location, and takes any GUID and either interface type). */
    char uri[PATH_MAX + 16], why[PATH_MAX + 256];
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
    Relay *relay = functions ? relay_new(functions, instanceName) : NULL;
    if (functions && !relay) {
        log_to_host(&target, 1, "fmi2Instantiate: out of memory");
        return NULL;
    }
    fmi2Component c = p_fmi2Instantiate(instanceName, fmuType, fmuGUID, uri, relay ? &relay->seen : functions,
                                        visible, loggingOn);
    if (c && relay) relay_keep(c, relay);
    else relay_free(relay);
    return c;
}

void fmi2FreeInstance(fmi2Component c) {
    if (p_fmi2FreeInstance) p_fmi2FreeInstance(c);
    if (c) relay_keep(c, NULL);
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
    return p_fmi2NewDiscreteStates ? p_fmi2NewDiscreteStates(c, info) : fmi2Error;
}

fmi2Status fmi2CompletedIntegratorStep(fmi2Component c, fmi2Boolean noSetFMUStatePriorToCurrentPoint,
                                       fmi2Boolean *enterEventMode, fmi2Boolean *terminateSimulation) {
    if (enterEventMode) *enterEventMode = fmi2False;
    if (terminateSimulation) *terminateSimulation = fmi2False;
    return p_fmi2CompletedIntegratorStep
               ? p_fmi2CompletedIntegratorStep(c, noSetFMUStatePriorToCurrentPoint, enterEventMode, terminateSimulation)
               : fmi2Error;
}

/* The status queries: an answer is written even where the library refuses the query. */
#define STATUS(name, type, none) \
    fmi2Status name(fmi2Component c, const fmi2StatusKind s, type *value) { \
        if (value) *value = none; \
        return p_##name ? p_##name(c, s, value) : fmi2Error; \
    }
STATUS(fmi2GetStatus, fmi2Status, fmi2OK)
STATUS(fmi2GetRealStatus, fmi2Real, 0.0)
STATUS(fmi2GetIntegerStatus, fmi2Integer, 0)
STATUS(fmi2GetBooleanStatus, fmi2Boolean, fmi2False)
STATUS(fmi2GetStringStatus, fmi2String, "")
