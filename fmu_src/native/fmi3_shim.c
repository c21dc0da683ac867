/* The FMU's FMI 3.0 binary: a thin shim over pythonfmu3's library (libpythonfmu-export.so).
 *
 * The fmi3Instantiate* calls make sure a Python interpreter runs in the process
 * (pyhost.c), load pythonfmu3's library beside this one and forward every FMI call to it
 * unchanged, so the FMU loads in any FMI host, Python or not, without LD_PRELOAD or
 * environment variables. Calls with output flags write every flag first, whatever the host
 * pre-set (pythonfmu3 0.3.4 leaves discreteStatesNeedUpdate and
 * nominalsOfContinuousStatesChanged unwritten: a host that pre-sets them to true iterates
 * fmi3UpdateDiscreteStates forever); the library then overwrites what it computes.
 * Generated once from fmi3FunctionTypes.h (fmpy's copy of the standard headers), then
 * written by hand where a call is special. */
#define _GNU_SOURCE
#include <dlfcn.h>
#include <pthread.h>
#include <stddef.h>
#include <stdlib.h>

#include <limits.h>

#include "fmi3Functions.h"
#include "fmuargs.h"
#include "pyhost.h"

/* Calls forwarded as they are: X(name, parameters, arguments). */
#define FORWARDED(X) \
    X(fmi3SetDebugLogging, (fmi3Instance instance, fmi3Boolean loggingOn, size_t nCategories, const fmi3String categories[]), (instance, loggingOn, nCategories, categories)) \
    X(fmi3ExitInitializationMode, (fmi3Instance instance), (instance)) \
    X(fmi3EnterEventMode, (fmi3Instance instance), (instance)) \
    X(fmi3Terminate, (fmi3Instance instance), (instance)) \
    X(fmi3Reset, (fmi3Instance instance), (instance)) \
    X(fmi3GetBinary, (fmi3Instance instance, const fmi3ValueReference valueReferences[], size_t nValueReferences, size_t valueSizes[], fmi3Binary values[], size_t nValues), (instance, valueReferences, nValueReferences, valueSizes, values, nValues)) \
    X(fmi3GetClock, (fmi3Instance instance, const fmi3ValueReference valueReferences[], size_t nValueReferences, fmi3Clock values[]), (instance, valueReferences, nValueReferences, values)) \
    X(fmi3SetBinary, (fmi3Instance instance, const fmi3ValueReference valueReferences[], size_t nValueReferences, const size_t valueSizes[], const fmi3Binary values[], size_t nValues), (instance, valueReferences, nValueReferences, valueSizes, values, nValues)) \
    X(fmi3SetClock, (fmi3Instance instance, const fmi3ValueReference valueReferences[], size_t nValueReferences, const fmi3Clock values[]), (instance, valueReferences, nValueReferences, values)) \
    X(fmi3GetNumberOfVariableDependencies, (fmi3Instance instance, fmi3ValueReference valueReference, size_t* nDependencies), (instance, valueReference, nDependencies)) \
    X(fmi3GetVariableDependencies, (fmi3Instance instance, fmi3ValueReference dependent, size_t elementIndicesOfDependent[], fmi3ValueReference independents[], size_t elementIndicesOfIndependents[], fmi3DependencyKind dependencyKinds[], size_t nDependencies), (instance, dependent, elementIndicesOfDependent, independents, elementIndicesOfIndependents, dependencyKinds, nDependencies)) \
    X(fmi3GetFMUState, (fmi3Instance instance, fmi3FMUState* FMUState), (instance, FMUState)) \
    X(fmi3SetFMUState, (fmi3Instance instance, fmi3FMUState FMUState), (instance, FMUState)) \
    X(fmi3FreeFMUState, (fmi3Instance instance, fmi3FMUState* FMUState), (instance, FMUState)) \
    X(fmi3SerializedFMUStateSize, (fmi3Instance instance, fmi3FMUState FMUState, size_t* size), (instance, FMUState, size)) \
    X(fmi3SerializeFMUState, (fmi3Instance instance, fmi3FMUState FMUState, fmi3Byte serializedState[], size_t size), (instance, FMUState, serializedState, size)) \
    X(fmi3DeserializeFMUState, (fmi3Instance instance, const fmi3Byte serializedState[], size_t size, fmi3FMUState* FMUState), (instance, serializedState, size, FMUState)) \
    X(fmi3GetDirectionalDerivative, (fmi3Instance instance, const fmi3ValueReference unknowns[], size_t nUnknowns, const fmi3ValueReference knowns[], size_t nKnowns, const fmi3Float64 seed[], size_t nSeed, fmi3Float64 sensitivity[], size_t nSensitivity), (instance, unknowns, nUnknowns, knowns, nKnowns, seed, nSeed, sensitivity, nSensitivity)) \
    X(fmi3GetAdjointDerivative, (fmi3Instance instance, const fmi3ValueReference unknowns[], size_t nUnknowns, const fmi3ValueReference knowns[], size_t nKnowns, const fmi3Float64 seed[], size_t nSeed, fmi3Float64 sensitivity[], size_t nSensitivity), (instance, unknowns, nUnknowns, knowns, nKnowns, seed, nSeed, sensitivity, nSensitivity)) \
    X(fmi3EnterConfigurationMode, (fmi3Instance instance), (instance)) \
    X(fmi3ExitConfigurationMode, (fmi3Instance instance), (instance)) \
    X(fmi3GetIntervalDecimal, (fmi3Instance instance, const fmi3ValueReference valueReferences[], size_t nValueReferences, fmi3Float64 intervals[], fmi3IntervalQualifier qualifiers[]), (instance, valueReferences, nValueReferences, intervals, qualifiers)) \
    X(fmi3GetIntervalFraction, (fmi3Instance instance, const fmi3ValueReference valueReferences[], size_t nValueReferences, fmi3UInt64 counters[], fmi3UInt64 resolutions[], fmi3IntervalQualifier qualifiers[]), (instance, valueReferences, nValueReferences, counters, resolutions, qualifiers)) \
    X(fmi3GetShiftDecimal, (fmi3Instance instance, const fmi3ValueReference valueReferences[], size_t nValueReferences, fmi3Float64 shifts[]), (instance, valueReferences, nValueReferences, shifts)) \
    X(fmi3GetShiftFraction, (fmi3Instance instance, const fmi3ValueReference valueReferences[], size_t nValueReferences, fmi3UInt64 counters[], fmi3UInt64 resolutions[]), (instance, valueReferences, nValueReferences, counters, resolutions)) \
    X(fmi3SetIntervalDecimal, (fmi3Instance instance, const fmi3ValueReference valueReferences[], size_t nValueReferences, const fmi3Float64 intervals[]), (instance, valueReferences, nValueReferences, intervals)) \
    X(fmi3SetIntervalFraction, (fmi3Instance instance, const fmi3ValueReference valueReferences[], size_t nValueReferences, const fmi3UInt64 counters[], const fmi3UInt64 resolutions[]), (instance, valueReferences, nValueReferences, counters, resolutions)) \
    X(fmi3SetShiftDecimal, (fmi3Instance instance, const fmi3ValueReference valueReferences[], size_t nValueReferences, const fmi3Float64 shifts[]), (instance, valueReferences, nValueReferences, shifts)) \
    X(fmi3SetShiftFraction, (fmi3Instance instance, const fmi3ValueReference valueReferences[], size_t nValueReferences, const fmi3UInt64 counters[], const fmi3UInt64 resolutions[]), (instance, valueReferences, nValueReferences, counters, resolutions)) \
    X(fmi3EvaluateDiscreteStates, (fmi3Instance instance), (instance)) \
    X(fmi3EnterContinuousTimeMode, (fmi3Instance instance), (instance)) \
    X(fmi3SetTime, (fmi3Instance instance, fmi3Float64 time), (instance, time)) \
    X(fmi3SetContinuousStates, (fmi3Instance instance, const fmi3Float64 continuousStates[], size_t nContinuousStates), (instance, continuousStates, nContinuousStates)) \
    X(fmi3GetContinuousStateDerivatives, (fmi3Instance instance, fmi3Float64 derivatives[], size_t nContinuousStates), (instance, derivatives, nContinuousStates)) \
    X(fmi3GetEventIndicators, (fmi3Instance instance, fmi3Float64 eventIndicators[], size_t nEventIndicators), (instance, eventIndicators, nEventIndicators)) \
    X(fmi3GetContinuousStates, (fmi3Instance instance, fmi3Float64 continuousStates[], size_t nContinuousStates), (instance, continuousStates, nContinuousStates)) \
    X(fmi3GetNominalsOfContinuousStates, (fmi3Instance instance, fmi3Float64 nominals[], size_t nContinuousStates), (instance, nominals, nContinuousStates)) \
    X(fmi3GetNumberOfEventIndicators, (fmi3Instance instance, size_t* nEventIndicators), (instance, nEventIndicators)) \
    X(fmi3GetNumberOfContinuousStates, (fmi3Instance instance, size_t* nContinuousStates), (instance, nContinuousStates)) \
    X(fmi3EnterStepMode, (fmi3Instance instance), (instance)) \
    X(fmi3GetOutputDerivatives, (fmi3Instance instance, const fmi3ValueReference valueReferences[], size_t nValueReferences, const fmi3Int32 orders[], fmi3Float64 values[], size_t nValues), (instance, valueReferences, nValueReferences, orders, values, nValues)) \
    X(fmi3ActivateModelPartition, (fmi3Instance instance, fmi3ValueReference clockReference, fmi3Float64 activationTime), (instance, clockReference, activationTime))

/* Value accessors: every variable of this FMU is a scalar, so one value per reference
 * (pythonfmu3 wrote two values for one reference, then the instance was broken). */
#define SCALAR_ACCESS(X) \
    X(fmi3GetFloat32, (fmi3Instance instance, const fmi3ValueReference valueReferences[], size_t nValueReferences, fmi3Float32 values[], size_t nValues), (instance, valueReferences, nValueReferences, values, nValues)) \
    X(fmi3GetFloat64, (fmi3Instance instance, const fmi3ValueReference valueReferences[], size_t nValueReferences, fmi3Float64 values[], size_t nValues), (instance, valueReferences, nValueReferences, values, nValues)) \
    X(fmi3GetInt8, (fmi3Instance instance, const fmi3ValueReference valueReferences[], size_t nValueReferences, fmi3Int8 values[], size_t nValues), (instance, valueReferences, nValueReferences, values, nValues)) \
    X(fmi3GetUInt8, (fmi3Instance instance, const fmi3ValueReference valueReferences[], size_t nValueReferences, fmi3UInt8 values[], size_t nValues), (instance, valueReferences, nValueReferences, values, nValues)) \
    X(fmi3GetInt16, (fmi3Instance instance, const fmi3ValueReference valueReferences[], size_t nValueReferences, fmi3Int16 values[], size_t nValues), (instance, valueReferences, nValueReferences, values, nValues)) \
    X(fmi3GetUInt16, (fmi3Instance instance, const fmi3ValueReference valueReferences[], size_t nValueReferences, fmi3UInt16 values[], size_t nValues), (instance, valueReferences, nValueReferences, values, nValues)) \
    X(fmi3GetInt32, (fmi3Instance instance, const fmi3ValueReference valueReferences[], size_t nValueReferences, fmi3Int32 values[], size_t nValues), (instance, valueReferences, nValueReferences, values, nValues)) \
    X(fmi3GetUInt32, (fmi3Instance instance, const fmi3ValueReference valueReferences[], size_t nValueReferences, fmi3UInt32 values[], size_t nValues), (instance, valueReferences, nValueReferences, values, nValues)) \
    X(fmi3GetInt64, (fmi3Instance instance, const fmi3ValueReference valueReferences[], size_t nValueReferences, fmi3Int64 values[], size_t nValues), (instance, valueReferences, nValueReferences, values, nValues)) \
    X(fmi3GetUInt64, (fmi3Instance instance, const fmi3ValueReference valueReferences[], size_t nValueReferences, fmi3UInt64 values[], size_t nValues), (instance, valueReferences, nValueReferences, values, nValues)) \
    X(fmi3GetBoolean, (fmi3Instance instance, const fmi3ValueReference valueReferences[], size_t nValueReferences, fmi3Boolean values[], size_t nValues), (instance, valueReferences, nValueReferences, values, nValues)) \
    X(fmi3GetString, (fmi3Instance instance, const fmi3ValueReference valueReferences[], size_t nValueReferences, fmi3String values[], size_t nValues), (instance, valueReferences, nValueReferences, values, nValues)) \
    X(fmi3SetFloat32, (fmi3Instance instance, const fmi3ValueReference valueReferences[], size_t nValueReferences, const fmi3Float32 values[], size_t nValues), (instance, valueReferences, nValueReferences, values, nValues)) \
    X(fmi3SetFloat64, (fmi3Instance instance, const fmi3ValueReference valueReferences[], size_t nValueReferences, const fmi3Float64 values[], size_t nValues), (instance, valueReferences, nValueReferences, values, nValues)) \
    X(fmi3SetInt8, (fmi3Instance instance, const fmi3ValueReference valueReferences[], size_t nValueReferences, const fmi3Int8 values[], size_t nValues), (instance, valueReferences, nValueReferences, values, nValues)) \
    X(fmi3SetUInt8, (fmi3Instance instance, const fmi3ValueReference valueReferences[], size_t nValueReferences, const fmi3UInt8 values[], size_t nValues), (instance, valueReferences, nValueReferences, values, nValues)) \
    X(fmi3SetInt16, (fmi3Instance instance, const fmi3ValueReference valueReferences[], size_t nValueReferences, const fmi3Int16 values[], size_t nValues), (instance, valueReferences, nValueReferences, values, nValues)) \
    X(fmi3SetUInt16, (fmi3Instance instance, const fmi3ValueReference valueReferences[], size_t nValueReferences, const fmi3UInt16 values[], size_t nValues), (instance, valueReferences, nValueReferences, values, nValues)) \
    X(fmi3SetInt32, (fmi3Instance instance, const fmi3ValueReference valueReferences[], size_t nValueReferences, const fmi3Int32 values[], size_t nValues), (instance, valueReferences, nValueReferences, values, nValues)) \
    X(fmi3SetUInt32, (fmi3Instance instance, const fmi3ValueReference valueReferences[], size_t nValueReferences, const fmi3UInt32 values[], size_t nValues), (instance, valueReferences, nValueReferences, values, nValues)) \
    X(fmi3SetInt64, (fmi3Instance instance, const fmi3ValueReference valueReferences[], size_t nValueReferences, const fmi3Int64 values[], size_t nValues), (instance, valueReferences, nValueReferences, values, nValues)) \
    X(fmi3SetUInt64, (fmi3Instance instance, const fmi3ValueReference valueReferences[], size_t nValueReferences, const fmi3UInt64 values[], size_t nValues), (instance, valueReferences, nValueReferences, values, nValues)) \
    X(fmi3SetBoolean, (fmi3Instance instance, const fmi3ValueReference valueReferences[], size_t nValueReferences, const fmi3Boolean values[], size_t nValues), (instance, valueReferences, nValueReferences, values, nValues)) \
    X(fmi3SetString, (fmi3Instance instance, const fmi3ValueReference valueReferences[], size_t nValueReferences, const fmi3String values[], size_t nValues), (instance, valueReferences, nValueReferences, values, nValues))

#define POINTER(name, params, args) static name##TYPE *p_##name;
FORWARDED(POINTER)
SCALAR_ACCESS(POINTER)
POINTER(fmi3InstantiateModelExchange, , )
POINTER(fmi3InstantiateCoSimulation, , )
POINTER(fmi3InstantiateScheduledExecution, , )
POINTER(fmi3FreeInstance, , )
POINTER(fmi3DoStep, , )
POINTER(fmi3UpdateDiscreteStates, , )
POINTER(fmi3CompletedIntegratorStep, , )
POINTER(fmi3EnterInitializationMode, , )

static void resolve(void *lib) {
#define RESOLVE(name, params, args) p_##name = (name##TYPE *)dlsym(lib, #name);
    FORWARDED(RESOLVE)
    SCALAR_ACCESS(RESOLVE)
    RESOLVE(fmi3InstantiateModelExchange, , )
    RESOLVE(fmi3InstantiateCoSimulation, , )
    RESOLVE(fmi3InstantiateScheduledExecution, , )
    RESOLVE(fmi3FreeInstance, , )
    RESOLVE(fmi3DoStep, , )
    RESOLVE(fmi3UpdateDiscreteStates, , )
    RESOLVE(fmi3CompletedIntegratorStep, , )
    RESOLVE(fmi3EnterInitializationMode, , )
}

/* A call into an instance that no fmi3Instantiate* returned is the host's error. */
#define FORWARD(name, params, args) \
    fmi3Status name params { return p_##name ? p_##name args : fmi3Error; }
FORWARDED(FORWARD)

/* ... and a count or an array that cannot be right is the host's error too. */
#define CHECKED(name, params, args) \
    fmi3Status name params { \
        if (!p_##name || nValues != nValueReferences || \
            (nValueReferences && (!valueReferences || !values))) return fmi3Error; \
        return p_##name args; \
    }
SCALAR_ACCESS(CHECKED)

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

/* What pythonfmu3's library gets as the host's logger: a relay that passes every message
 * with a valid category of the modelDescription and a non-NULL text, whatever the library
 * passes (pythonfmu 0.7's FMI 2.0 library passes a NULL category; the relay keeps both
 * FMUs alike). One per instance, freed at fmi3FreeInstance. */
typedef struct Relay {
    fmi3InstanceEnvironment env;
    fmi3LogMessageCallback logMessage;
    fmi3Instance instance;
    struct Relay *next;
} Relay;

static pthread_mutex_t relays_lock = PTHREAD_MUTEX_INITIALIZER;
static Relay *relays;

static fmi3String category_of(fmi3Status status) {
    switch (status) {
    case fmi3Warning: return "logStatusWarning";
    case fmi3Discard: return "logStatusDiscard";
    case fmi3Error: return "logStatusError";
    case fmi3Fatal: return "logStatusFatal";
    default: return "logAll";
    }
}

static void relay_log(fmi3InstanceEnvironment env, fmi3Status status, fmi3String category, fmi3String message) {
    const Relay *r = env;
    if (!r || !r->logMessage) return;
    r->logMessage(r->env, status, category && *category ? category : category_of(status), message ? message : "");
}

/* A relay for the host's logger (NULL if the host gave none, or out of memory). */
static Relay *relay_new(fmi3InstanceEnvironment env, fmi3LogMessageCallback logMessage) {
    Relay *r = logMessage ? calloc(1, sizeof *r) : NULL;
    if (r) {
        r->env = env;
        r->logMessage = logMessage;
    }
    return r;
}

/* Keep r while instance lives (r NULL: release instance's); returns instance. */
static fmi3Instance relay_keep(fmi3Instance instance, Relay *r) {
    Relay *gone = NULL;
    if (!instance) {
        free(r);
        return NULL;
    }
    pthread_mutex_lock(&relays_lock);
    if (r) {
        r->instance = instance;
        r->next = relays;
        relays = r;
    } else {
        for (Relay **p = &relays; *p; p = &(*p)->next)
            if ((*p)->instance == instance) {
                gone = *p;
                *p = gone->next;
                break;
            }
    }
    pthread_mutex_unlock(&relays_lock);
    free(gone);
    return instance;
}

/* The library's logger arguments: the relay, or the host's own if there is none. */
#define RELAYED(r, env, logMessage) ((r) ? (fmi3InstanceEnvironment)(r) : (env)), ((r) ? relay_log : (logMessage))

/* Check what pythonfmu3's library does not (it crashes on a missing resource folder and
 * takes any token), load Python and the library; 0 (after logging why) if impossible. */
static int ready(LogTarget *target, fmi3String token, fmi3String resourcePath) {
    char why[PATH_MAX + 256];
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

const char *fmi3GetVersion(void) { return fmi3Version; }

fmi3Instance fmi3InstantiateModelExchange(fmi3String instanceName, fmi3String instantiationToken,
                                          fmi3String resourcePath, fmi3Boolean visible, fmi3Boolean loggingOn,
                                          fmi3InstanceEnvironment instanceEnvironment,
                                          fmi3LogMessageCallback logMessage) {
    LogTarget target = {instanceEnvironment, logMessage, loggingOn};
    if (!ready(&target, instantiationToken, resourcePath) || !p_fmi3InstantiateModelExchange) return NULL;
    Relay *r = relay_new(instanceEnvironment, logMessage);
    return relay_keep(p_fmi3InstantiateModelExchange(instanceName, instantiationToken, resourcePath, visible,
                                                     loggingOn, RELAYED(r, instanceEnvironment, logMessage)),
                      r);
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
    if (!ready(&target, instantiationToken, resourcePath) || !p_fmi3InstantiateCoSimulation) return NULL;
    Relay *r = relay_new(instanceEnvironment, logMessage);
    /* The callbacks that take the instance environment are relayed or withheld: the library
     * would pass them the relay's (it calls none of them: no intermediate update). */
    (void)intermediateUpdate;
    return relay_keep(p_fmi3InstantiateCoSimulation(instanceName, instantiationToken, resourcePath, visible,
                                                    loggingOn, eventModeUsed, earlyReturnAllowed,
                                                    requiredIntermediateVariables, nRequiredIntermediateVariables,
                                                    RELAYED(r, instanceEnvironment, logMessage), NULL),
                      r);
}

fmi3Instance fmi3InstantiateScheduledExecution(fmi3String instanceName, fmi3String instantiationToken,
                                               fmi3String resourcePath, fmi3Boolean visible,
                                               fmi3Boolean loggingOn, fmi3InstanceEnvironment instanceEnvironment,
                                               fmi3LogMessageCallback logMessage,
                                               fmi3ClockUpdateCallback clockUpdate,
                                               fmi3LockPreemptionCallback lockPreemption,
                                               fmi3UnlockPreemptionCallback unlockPreemption) {
    LogTarget target = {instanceEnvironment, logMessage, loggingOn};
    if (!ready(&target, instantiationToken, resourcePath) || !p_fmi3InstantiateScheduledExecution) return NULL;
    Relay *r = relay_new(instanceEnvironment, logMessage);
    /* As for Co-Simulation: no callback would get the host's environment (the library calls
     * none of these). */
    (void)clockUpdate;
    (void)lockPreemption;
    (void)unlockPreemption;
    return relay_keep(p_fmi3InstantiateScheduledExecution(instanceName, instantiationToken, resourcePath, visible,
                                                          loggingOn, RELAYED(r, instanceEnvironment, logMessage),
                                                          NULL, NULL, NULL),
                      r);
}

void fmi3FreeInstance(fmi3Instance instance) {
    if (p_fmi3FreeInstance) p_fmi3FreeInstance(instance);
    if (instance) relay_keep(instance, NULL);
}

/* pythonfmu3 drops startTime: it is handed to the slave as fmi3SetTime in Initialization
 * Mode (the slave takes it as the time of the initial sample), so that a Model Exchange
 * run starting at t > 0 announces no time event in its past. */
fmi3Status fmi3EnterInitializationMode(fmi3Instance instance, fmi3Boolean toleranceDefined,
                                       fmi3Float64 tolerance, fmi3Float64 startTime,
                                       fmi3Boolean stopTimeDefined, fmi3Float64 stopTime) {
    if (!p_fmi3EnterInitializationMode || !p_fmi3SetTime) return fmi3Error;
    fmi3Status status = p_fmi3EnterInitializationMode(instance, toleranceDefined, tolerance, startTime,
                                                      stopTimeDefined, stopTime);
    if (status > fmi3Warning) return status;
    fmi3Status timed = p_fmi3SetTime(instance, startTime);
    return timed > status ? timed : status;
}

fmi3Status fmi3DoStep(fmi3Instance instance, fmi3Float64 currentCommunicationPoint,
                      fmi3Float64 communicationStepSize, fmi3Boolean noSetFMUStatePriorToCurrentPoint,
                      fmi3Boolean *eventHandlingNeeded, fmi3Boolean *terminateSimulation, fmi3Boolean *earlyReturn,
                      fmi3Float64 *lastSuccessfulTime) {
    if (eventHandlingNeeded) *eventHandlingNeeded = fmi3False;
    if (terminateSimulation) *terminateSimulation = fmi3False;
    if (earlyReturn) *earlyReturn = fmi3False;
    if (lastSuccessfulTime) *lastSuccessfulTime = currentCommunicationPoint;
    return p_fmi3DoStep ? p_fmi3DoStep(instance, currentCommunicationPoint, communicationStepSize,
                                       noSetFMUStatePriorToCurrentPoint, eventHandlingNeeded, terminateSimulation,
                                       earlyReturn, lastSuccessfulTime)
                        : fmi3Error;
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
    return p_fmi3UpdateDiscreteStates
               ? p_fmi3UpdateDiscreteStates(instance, discreteStatesNeedUpdate, terminateSimulation,
                                            nominalsOfContinuousStatesChanged, valuesOfContinuousStatesChanged,
                                            nextEventTimeDefined, nextEventTime)
               : fmi3Error;
}

/* pythonfmu3's library does not tell the slave of a completed integrator step; the slave
 * needs it (Model Exchange's running peaks are taken at the points the host accepted), so
 * the shim says it through fmi3SetFloat64 of a value reference that no variable has
 * (HalfCarSeat_fmi3.ACCEPTED_POINT_VR). */
#define ACCEPTED_POINT_VR 0x7FFFFFFFu

fmi3Status fmi3CompletedIntegratorStep(fmi3Instance instance, fmi3Boolean noSetFMUStatePriorToCurrentPoint,
                                       fmi3Boolean *enterEventMode, fmi3Boolean *terminateSimulation) {
    if (enterEventMode) *enterEventMode = fmi3False;
    if (terminateSimulation) *terminateSimulation = fmi3False;
    if (!p_fmi3SetFloat64) return fmi3Error;
    const fmi3ValueReference accepted = ACCEPTED_POINT_VR;
    const fmi3Float64 unused = 0.0;
    fmi3Status status = p_fmi3SetFloat64(instance, &accepted, 1, &unused, 1);
    if (status > fmi3Warning) return status;
    return p_fmi3CompletedIntegratorStep
               ? p_fmi3CompletedIntegratorStep(instance, noSetFMUStatePriorToCurrentPoint, enterEventMode,
                                               terminateSimulation)
               : fmi3Error;
}
