/* A first-order lag with an interface of every FMI 3.0 scalar type and an array
 * (FMI 3.0 co-simulation).
 *
 *   x' = on ? (hold ? 0 : -a x + u) : 0,  x(0) = 0     (a: Float32, u: Float32 input)
 *   err = (x - r)^2 (mode = squared) or |x - r| (mode = absolute)      (Float32 output)
 *   dev = (n - 3)^2                                                   (Int32 output)
 *   int_sum = i8 + u8 + i16 + u16 + i32 + u32 + i64 + u64 (mod 2^64)   (Int64 output)
 *   tag_len = strlen(tag), blob_len = size of blob                     (UInt8, UInt32)
 *   xs = A x (A: a Float64 array of 2 parameters, xs: a Float64 array of 2 outputs)
 *   x64 = x in double precision (Float64 output)
 *
 * x is advanced exactly (x relaxes to u / a over each internal step of 1 ms); the time is
 * counted in internal steps (start time + steps * 1 ms), so the lastSuccessfulTime it
 * reports may differ from t + h by a rounding unit, as the Modelica Reference FMUs'. */
#include <math.h>
#include <stdint.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "fmi3Functions.h"

typedef enum {
    vr_time, vr_a, vr_n, vr_on, vr_r, vr_mode, vr_tag, vr_blob, vr_i8, vr_u8, vr_i16, vr_u16,
    vr_i32, vr_u32, vr_i64, vr_u64, vr_A, vr_u, vr_hold, vr_x, vr_err, vr_dev, vr_int_sum,
    vr_tag_len, vr_blob_len, vr_xs, vr_x64
} ValueReference;

#define STEP 1e-3
#define MAX_TEXT 256

typedef struct {
    float a, u;
    double x; /* the state in double precision; the output x is its Float32 rounding */
    int32_t n, i32;
    fmi3Boolean on, hold;
    double r, A[2];
    int64_t mode, i64;
    int8_t i8;
    uint8_t u8;
    int16_t i16;
    uint16_t u16;
    uint32_t u32;
    uint64_t u64;
    char tag[MAX_TEXT];
    uint8_t blob[MAX_TEXT];
    size_t blob_size;
    double start;
    long long steps;
} Data;

typedef struct {
    fmi3InstanceEnvironment env;
    fmi3LogMessageCallback log;
    Data d;
} Model;

static const Data defaults = {.a = 1.0f, .r = 1.0, .mode = 1, .A = {1.0, 2.0}, .blob = {1, 2}, .blob_size = 2};

static fmi3Status fail(Model *m, const char *message) {
    if (m->log) m->log(m->env, fmi3Error, "error", message);
    return fmi3Error;
}

static double now(const Model *m) { return m->d.start + m->d.steps * STEP; }

static float err(const Data *d) {
    double e = d->x - d->r;
    return (float)(d->mode == 2 ? fabs(e) : e * e);
}

const char *fmi3GetVersion(void) { return fmi3Version; }

fmi3Status fmi3SetDebugLogging(fmi3Instance instance, fmi3Boolean loggingOn, size_t nCategories,
                               const fmi3String categories[]) {
    (void)instance; (void)loggingOn; (void)nCategories; (void)categories;
    return fmi3OK;
}

fmi3Instance fmi3InstantiateCoSimulation(fmi3String instanceName, fmi3String instantiationToken,
                                         fmi3String resourcePath, fmi3Boolean visible,
                                         fmi3Boolean loggingOn, fmi3Boolean eventModeUsed,
                                         fmi3Boolean earlyReturnAllowed,
                                         const fmi3ValueReference requiredIntermediateVariables[],
                                         size_t nRequiredIntermediateVariables,
                                         fmi3InstanceEnvironment instanceEnvironment,
                                         fmi3LogMessageCallback logMessage,
                                         fmi3IntermediateUpdateCallback intermediateUpdate) {
    (void)instanceName; (void)resourcePath; (void)visible; (void)loggingOn; (void)eventModeUsed;
    (void)earlyReturnAllowed; (void)requiredIntermediateVariables;
    (void)nRequiredIntermediateVariables; (void)intermediateUpdate;
    if (!instantiationToken || strcmp(instantiationToken, "{0b7e8c52-typed-0003}")) return NULL;
    Model *m = calloc(1, sizeof(Model));
    if (!m) return NULL;
    m->env = instanceEnvironment;
    m->log = logMessage;
    m->d = defaults;
    return m;
}

void fmi3FreeInstance(fmi3Instance instance) { free(instance); }

fmi3Status fmi3EnterInitializationMode(fmi3Instance instance, fmi3Boolean toleranceDefined,
                                       fmi3Float64 tolerance, fmi3Float64 startTime,
                                       fmi3Boolean stopTimeDefined, fmi3Float64 stopTime) {
    Model *m = instance;
    (void)toleranceDefined; (void)tolerance; (void)stopTimeDefined; (void)stopTime;
    m->d.start = startTime;
    m->d.steps = 0;
    return fmi3OK;
}

fmi3Status fmi3ExitInitializationMode(fmi3Instance instance) { (void)instance; return fmi3OK; }
fmi3Status fmi3Terminate(fmi3Instance instance) { (void)instance; return fmi3OK; }

fmi3Status fmi3Reset(fmi3Instance instance) {
    ((Model *)instance)->d = defaults;
    return fmi3OK;
}

fmi3Status fmi3EnterStepMode(fmi3Instance instance) { (void)instance; return fmi3OK; }

fmi3Status fmi3DoStep(fmi3Instance instance, fmi3Float64 currentCommunicationPoint,
                      fmi3Float64 communicationStepSize, fmi3Boolean noSetFMUStatePriorToCurrentPoint,
                      fmi3Boolean *eventHandlingNeeded, fmi3Boolean *terminateSimulation,
                      fmi3Boolean *earlyReturn, fmi3Float64 *lastSuccessfulTime) {
    Model *m = instance;
    Data *d = &m->d;
    (void)noSetFMUStatePriorToCurrentPoint;
    *eventHandlingNeeded = fmi3False;
    *terminateSimulation = fmi3False;
    *earlyReturn = fmi3False;
    *lastSuccessfulTime = now(m);
    if (fabs(currentCommunicationPoint - now(m)) > 0.5 * STEP)
        return fail(m, "fmi3DoStep: currentCommunicationPoint is not where the last step ended");
    double end = currentCommunicationPoint + communicationStepSize;
    double x = d->x, decay = exp(-d->a * STEP), target = d->a != 0 ? d->u / d->a : 0.0;
    while (now(m) + 0.5 * STEP < end) {
        if (d->on && !d->hold) x = d->a != 0 ? target + (x - target) * decay : x + d->u * STEP;
        d->steps++;
    }
    d->x = x;
    *lastSuccessfulTime = now(m);
    return fmi3OK;
}

/* ---- values ---------------------------------------------------------------------- */

#define GETTER(Type, ctype, CASES)                                                         \
    fmi3Status fmi3Get##Type(fmi3Instance instance, const fmi3ValueReference vr[], size_t nvr, \
                             ctype values[], size_t nValues) {                             \
        Model *m = instance;                                                               \
        Data *d = &m->d;                                                                   \
        size_t k = 0;                                                                      \
        (void)d;                                                                           \
        for (size_t i = 0; i < nvr; i++) {                                                 \
            switch (vr[i]) {                                                               \
                CASES                                                                      \
                default: return fail(m, "fmi3Get" #Type ": not a " #Type " variable");     \
            }                                                                              \
        }                                                                                  \
        if (k != nValues) return fail(m, "fmi3Get" #Type ": wrong nValues");               \
        return fmi3OK;                                                                     \
    }
#define ONE(ref, expr) case ref: if (k >= nValues) return fail(m, "nValues too small"); values[k++] = (expr); break;

GETTER(Float32, fmi3Float32, ONE(vr_a, d->a) ONE(vr_u, d->u) ONE(vr_x, (float)d->x) ONE(vr_err, err(d)))
GETTER(Float64, fmi3Float64, ONE(vr_time, now(m)) ONE(vr_r, d->r) ONE(vr_x64, d->x)
       case vr_A: if (k + 2 > nValues) return fail(m, "nValues too small");
                  values[k++] = d->A[0]; values[k++] = d->A[1]; break;
       case vr_xs: if (k + 2 > nValues) return fail(m, "nValues too small");
                   values[k++] = d->A[0] * d->x; values[k++] = d->A[1] * d->x; break;)
GETTER(Int8, fmi3Int8, ONE(vr_i8, d->i8))
GETTER(UInt8, fmi3UInt8, ONE(vr_u8, d->u8) ONE(vr_tag_len, (uint8_t)strlen(d->tag)))
GETTER(Int16, fmi3Int16, ONE(vr_i16, d->i16))
GETTER(UInt16, fmi3UInt16, ONE(vr_u16, d->u16))
GETTER(Int32, fmi3Int32, ONE(vr_n, d->n) ONE(vr_i32, d->i32) ONE(vr_dev, (d->n - 3) * (d->n - 3)))
GETTER(UInt32, fmi3UInt32, ONE(vr_u32, d->u32) ONE(vr_blob_len, (uint32_t)d->blob_size))
GETTER(Int64, fmi3Int64, ONE(vr_mode, d->mode) ONE(vr_i64, d->i64)
       ONE(vr_int_sum, (int64_t)((uint64_t)d->i8 + d->u8 + (uint64_t)d->i16 + d->u16 + (uint64_t)d->i32
                                 + d->u32 + (uint64_t)d->i64 + d->u64)))
GETTER(UInt64, fmi3UInt64, ONE(vr_u64, d->u64))
GETTER(Boolean, fmi3Boolean, ONE(vr_on, d->on) ONE(vr_hold, d->hold))
GETTER(String, fmi3String, ONE(vr_tag, d->tag))

fmi3Status fmi3GetBinary(fmi3Instance instance, const fmi3ValueReference vr[], size_t nvr,
                         size_t valueSizes[], fmi3Binary values[], size_t nValues) {
    Model *m = instance;
    if (nvr != nValues) return fail(m, "fmi3GetBinary: wrong nValues");
    for (size_t i = 0; i < nvr; i++) {
        if (vr[i] != vr_blob) return fail(m, "fmi3GetBinary: not a Binary variable");
        values[i] = m->d.blob;
        valueSizes[i] = m->d.blob_size;
    }
    return fmi3OK;
}

#define SETTER(Type, ctype, CASES)                                                         \
    fmi3Status fmi3Set##Type(fmi3Instance instance, const fmi3ValueReference vr[], size_t nvr, \
                             const ctype values[], size_t nValues) {                       \
        Model *m = instance;                                                               \
        Data *d = &m->d;                                                                   \
        size_t k = 0;                                                                      \
        for (size_t i = 0; i < nvr; i++) {                                                 \
            if (k >= nValues) return fail(m, "fmi3Set" #Type ": nValues too small");       \
            switch (vr[i]) {                                                               \
                CASES                                                                      \
                default: return fail(m, "fmi3Set" #Type ": not a settable " #Type " variable"); \
            }                                                                              \
        }                                                                                  \
        if (k != nValues) return fail(m, "fmi3Set" #Type ": wrong nValues");               \
        return fmi3OK;                                                                     \
    }
#define PUT(ref, field) case ref: d->field = values[k++]; break;

SETTER(Float32, fmi3Float32, PUT(vr_a, a) PUT(vr_u, u))
SETTER(Float64, fmi3Float64, PUT(vr_r, r)
       case vr_A: if (k + 2 > nValues) return fail(m, "nValues too small");
                  d->A[0] = values[k++]; d->A[1] = values[k++]; break;)
SETTER(Int8, fmi3Int8, PUT(vr_i8, i8))
SETTER(UInt8, fmi3UInt8, PUT(vr_u8, u8))
SETTER(Int16, fmi3Int16, PUT(vr_i16, i16))
SETTER(UInt16, fmi3UInt16, PUT(vr_u16, u16))
SETTER(Int32, fmi3Int32, PUT(vr_n, n) PUT(vr_i32, i32))
SETTER(UInt32, fmi3UInt32, PUT(vr_u32, u32))
SETTER(Int64, fmi3Int64,
       case vr_mode: if (values[k] != 1 && values[k] != 2) return fail(m, "mode must be 1 or 2");
                     d->mode = values[k++]; break;
       PUT(vr_i64, i64))
SETTER(UInt64, fmi3UInt64, PUT(vr_u64, u64))
SETTER(Boolean, fmi3Boolean, PUT(vr_on, on) PUT(vr_hold, hold))
SETTER(String, fmi3String,
       case vr_tag: if (!values[k] || strlen(values[k]) >= MAX_TEXT) return fail(m, "tag too long");
                    strcpy(d->tag, values[k++]); break;)

fmi3Status fmi3SetBinary(fmi3Instance instance, const fmi3ValueReference vr[], size_t nvr,
                         const size_t valueSizes[], const fmi3Binary values[], size_t nValues) {
    Model *m = instance;
    if (nvr != nValues) return fail(m, "fmi3SetBinary: wrong nValues");
    for (size_t i = 0; i < nvr; i++) {
        if (vr[i] != vr_blob) return fail(m, "fmi3SetBinary: not a Binary variable");
        if (valueSizes[i] > MAX_TEXT) return fail(m, "fmi3SetBinary: blob too long");
        memcpy(m->d.blob, values[i], valueSizes[i]);
        m->d.blob_size = valueSizes[i];
    }
    return fmi3OK;
}
