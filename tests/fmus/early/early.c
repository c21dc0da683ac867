/* A damped oscillator m x'' + c x' + k x = 0, x(0) = x0, x'(0) = 0 (FMI 2.0 co-simulation).
 *
 * Like FMUs exported by Hopsan, it reads its parameters only when it enters Initialization
 * Mode: a value set later is accepted (status OK) but used only from the next
 * fmi2EnterInitializationMode on, and fmi2Reset keeps the values in use. A host that sets
 * parameters in Initialization Mode therefore simulates the defaults on a fresh instance and
 * the previous run's values after a reset. fmi2GetReal of a parameter returns the value in
 * use. Outputs: x and ise, the integral of x^2 since t = 0 (classical RK4, 1 ms steps at
 * most, each cut into `substeps`). Its Boolean `flip` starts x at -x0, its String `label`
 * is counted by the Integer output `label_len`: the FMI 2.0 types, read the same way. */
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "fmi2Functions.h"

typedef enum { vr_m, vr_k, vr_c, vr_x0, vr_x, vr_ise, vr_flip, vr_substeps, vr_label, vr_label_len } ValueReference;
#define N_PARAMETERS 4
#define MAX_LABEL 256

typedef struct {
    fmi2Boolean flip;
    fmi2Integer substeps;
    char label[MAX_LABEL];
} Typed;

static const Typed typed_defaults = {fmi2False, 1, ""};
#define MAX_STEP 1e-3

static const double defaults[N_PARAMETERS] = {1.0, 1.0, 0.5, 1.0};

typedef struct {
    fmi2CallbackFunctions cb;
    char name[64];
    double given[N_PARAMETERS]; /* as last set */
    double used[N_PARAMETERS];  /* taken from given at fmi2EnterInitializationMode */
    Typed typed_given, typed_used;
    double x, v, ise, time;
} Model;

static fmi2Status fail(Model *m, const char *message) {
    if (m->cb.logger) m->cb.logger(m->cb.componentEnvironment, m->name, fmi2Error, "error", message);
    return fmi2Error;
}

const char *fmi2GetTypesPlatform(void) { return fmi2TypesPlatform; }
const char *fmi2GetVersion(void) { return fmi2Version; }

fmi2Status fmi2SetDebugLogging(fmi2Component c, fmi2Boolean loggingOn, size_t nCategories,
                               const fmi2String categories[]) {
    (void)c; (void)loggingOn; (void)nCategories; (void)categories;
    return fmi2OK;
}

fmi2Component fmi2Instantiate(fmi2String instanceName, fmi2Type fmuType, fmi2String fmuGUID,
                              fmi2String fmuResourceLocation, const fmi2CallbackFunctions *functions,
                              fmi2Boolean visible, fmi2Boolean loggingOn) {
    (void)fmuResourceLocation; (void)visible; (void)loggingOn;
    if (fmuType != fmi2CoSimulation || !fmuGUID || strcmp(fmuGUID, "{5d1f6a0e-early-0001}")) return NULL;
    Model *m = calloc(1, sizeof(Model));
    if (!m) return NULL;
    if (functions) m->cb = *functions;
    snprintf(m->name, sizeof m->name, "%s", instanceName ? instanceName : "");
    memcpy(m->given, defaults, sizeof defaults);
    memcpy(m->used, defaults, sizeof defaults);
    m->typed_given = m->typed_used = typed_defaults;
    m->x = defaults[vr_x0];
    return m;
}

void fmi2FreeInstance(fmi2Component c) { free(c); }

fmi2Status fmi2SetupExperiment(fmi2Component c, fmi2Boolean toleranceDefined, fmi2Real tolerance,
                               fmi2Real startTime, fmi2Boolean stopTimeDefined, fmi2Real stopTime) {
    (void)toleranceDefined; (void)tolerance; (void)stopTimeDefined; (void)stopTime;
    ((Model *)c)->time = startTime;
    return fmi2OK;
}

fmi2Status fmi2EnterInitializationMode(fmi2Component c) {
    Model *m = c;
    memcpy(m->used, m->given, sizeof m->used);
    m->typed_used = m->typed_given;
    m->x = m->typed_used.flip ? -m->used[vr_x0] : m->used[vr_x0];
    m->v = 0.0;
    m->ise = 0.0;
    return fmi2OK;
}

fmi2Status fmi2ExitInitializationMode(fmi2Component c) { (void)c; return fmi2OK; }
fmi2Status fmi2Terminate(fmi2Component c) { (void)c; return fmi2OK; }

fmi2Status fmi2Reset(fmi2Component c) {
    Model *m = c; /* the parameters in use stay (the behaviour this FMU reproduces) */
    m->time = 0.0;
    m->x = m->typed_used.flip ? -m->used[vr_x0] : m->used[vr_x0];
    m->v = 0.0;
    m->ise = 0.0;
    return fmi2OK;
}

fmi2Status fmi2GetReal(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, fmi2Real value[]) {
    Model *m = c;
    for (size_t i = 0; i < nvr; i++) {
        if (vr[i] < N_PARAMETERS) value[i] = m->used[vr[i]];
        else if (vr[i] == vr_x) value[i] = m->x;
        else if (vr[i] == vr_ise) value[i] = m->ise;
        else return fail(m, "fmi2GetReal: unknown value reference");
    }
    return fmi2OK;
}

fmi2Status fmi2SetReal(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, const fmi2Real value[]) {
    Model *m = c;
    for (size_t i = 0; i < nvr; i++) {
        if (vr[i] >= N_PARAMETERS) return fail(m, "fmi2SetReal: only parameters can be set");
        m->given[vr[i]] = value[i];
    }
    return fmi2OK;
}

fmi2Status fmi2GetInteger(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, fmi2Integer value[]) {
    Model *m = c;
    for (size_t i = 0; i < nvr; i++) {
        if (vr[i] == vr_substeps) value[i] = m->typed_used.substeps;
        else if (vr[i] == vr_label_len) value[i] = (fmi2Integer)strlen(m->typed_used.label);
        else return fail(m, "fmi2GetInteger: not an Integer variable");
    }
    return fmi2OK;
}

fmi2Status fmi2SetInteger(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, const fmi2Integer value[]) {
    Model *m = c;
    for (size_t i = 0; i < nvr; i++) {
        if (vr[i] != vr_substeps) return fail(m, "fmi2SetInteger: not a settable Integer variable");
        if (value[i] < 1 || value[i] > 100) return fail(m, "fmi2SetInteger: substeps must be in [1, 100]");
        m->typed_given.substeps = value[i];
    }
    return fmi2OK;
}

fmi2Status fmi2GetBoolean(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, fmi2Boolean value[]) {
    Model *m = c;
    for (size_t i = 0; i < nvr; i++) {
        if (vr[i] != vr_flip) return fail(m, "fmi2GetBoolean: not a Boolean variable");
        value[i] = m->typed_used.flip;
    }
    return fmi2OK;
}

fmi2Status fmi2SetBoolean(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, const fmi2Boolean value[]) {
    Model *m = c;
    for (size_t i = 0; i < nvr; i++) {
        if (vr[i] != vr_flip) return fail(m, "fmi2SetBoolean: not a Boolean variable");
        m->typed_given.flip = value[i];
    }
    return fmi2OK;
}

fmi2Status fmi2GetString(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, fmi2String value[]) {
    Model *m = c;
    for (size_t i = 0; i < nvr; i++) {
        if (vr[i] != vr_label) return fail(m, "fmi2GetString: not a String variable");
        value[i] = m->typed_used.label;
    }
    return fmi2OK;
}

fmi2Status fmi2SetString(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, const fmi2String value[]) {
    Model *m = c;
    for (size_t i = 0; i < nvr; i++) {
        if (vr[i] != vr_label) return fail(m, "fmi2SetString: not a String variable");
        if (!value[i] || strlen(value[i]) >= MAX_LABEL) return fail(m, "fmi2SetString: label too long");
        strcpy(m->typed_given.label, value[i]);
    }
    return fmi2OK;
}

static void rates(const Model *m, const double y[3], double dy[3]) {
    dy[0] = y[1];
    dy[1] = -(m->used[vr_c] * y[1] + m->used[vr_k] * y[0]) / m->used[vr_m];
    dy[2] = y[0] * y[0];
}

fmi2Status fmi2DoStep(fmi2Component c, fmi2Real t, fmi2Real h, fmi2Boolean noSetFMUStatePriorToCurrentPoint) {
    Model *m = c;
    (void)noSetFMUStatePriorToCurrentPoint;
    if (fabs(t - m->time) > 1e-9 * fmax(1.0, fabs(t))) return fail(m, "fmi2DoStep: not where the last step ended");
    if (!(h > 0)) return fail(m, "fmi2DoStep: step size must be > 0");
    long n = (long)ceil(h / MAX_STEP - 1e-9) * m->typed_used.substeps;
    double dt = h / n, y[3] = {m->x, m->v, m->ise}, k1[3], k2[3], k3[3], k4[3], z[3];
    for (long s = 0; s < n; s++) {
        rates(m, y, k1);
        for (int i = 0; i < 3; i++) z[i] = y[i] + dt / 2 * k1[i];
        rates(m, z, k2);
        for (int i = 0; i < 3; i++) z[i] = y[i] + dt / 2 * k2[i];
        rates(m, z, k3);
        for (int i = 0; i < 3; i++) z[i] = y[i] + dt * k3[i];
        rates(m, z, k4);
        for (int i = 0; i < 3; i++) y[i] += dt / 6 * (k1[i] + 2 * k2[i] + 2 * k3[i] + k4[i]);
    }
    m->x = y[0];
    m->v = y[1];
    m->ise = y[2];
    m->time = t + h;
    return fmi2OK;
}

fmi2Status fmi2GetStatus(fmi2Component c, const fmi2StatusKind s, fmi2Status *value) {
    (void)c; (void)s; *value = fmi2OK;
    return fmi2OK;
}

fmi2Status fmi2GetRealStatus(fmi2Component c, const fmi2StatusKind s, fmi2Real *value) {
    Model *m = c;
    if (s != fmi2LastSuccessfulTime) return fmi2Discard;
    *value = m->time;
    return fmi2OK;
}
