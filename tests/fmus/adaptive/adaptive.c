/* A damped oscillator m x'' + c x' + k x = 0, x(0) = x0, x'(0) = 0, integrated by a
 * variable-step solver (FMI 2.0 co-simulation).
 *
 * The solver is the embedded Bogacki-Shampine 3(2) pair with error control: the relative
 * tolerance is the one given to fmi2SetupExperiment (toleranceDefined), else a coarse
 * 1e-2; the absolute tolerance is a thousandth of it. Like any variable-step solver it
 * carries its step size from one doStep to the next, and that step size is not part of the
 * FMU state (fmi2GetFMUstate saves the model's state and time only), so continuing from a
 * restored state agrees with the first continuation to within the tolerance, not bit for
 * bit. A doStep that needs more than MAX_STEPS internal steps fails ("too much work", as
 * CVODE's mxstep). Outputs: x, ise (the integral of x^2 since t = 0) and steps (accepted
 * internal steps since t = 0). */
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "fmi2Functions.h"

typedef enum { vr_m, vr_k, vr_c, vr_x0, vr_x, vr_ise, vr_steps, vr_rtol } ValueReference;
#define N_PARAMETERS 4
#define DEFAULT_RTOL 1e-2
#define MAX_STEPS 50000

static const double defaults[N_PARAMETERS] = {1.0, 1.0, 0.5, 1.0};

typedef struct {
    double y[3]; /* x, v, ise */
    double time;
    int steps;
} State;

typedef struct {
    fmi2CallbackFunctions cb;
    char name[64];
    double p[N_PARAMETERS];
    double rtol, h; /* h: the solver's next step size, kept across doSteps */
    State s;
} Model;

static fmi2Status fail(Model *m, const char *message) {
    if (m->cb.logger) m->cb.logger(m->cb.componentEnvironment, m->name, fmi2Error, "error", message);
    return fmi2Error;
}

static void start(Model *m) {
    memset(&m->s, 0, sizeof m->s);
    m->s.y[0] = m->p[vr_x0];
    m->h = 0.0;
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
    if (fmuType != fmi2CoSimulation || !fmuGUID || strcmp(fmuGUID, "{9c3a7d41-adaptive-0002}")) return NULL;
    Model *m = calloc(1, sizeof(Model));
    if (!m) return NULL;
    if (functions) m->cb = *functions;
    snprintf(m->name, sizeof m->name, "%s", instanceName ? instanceName : "");
    memcpy(m->p, defaults, sizeof defaults);
    m->rtol = DEFAULT_RTOL;
    start(m);
    return m;
}

void fmi2FreeInstance(fmi2Component c) { free(c); }

fmi2Status fmi2SetupExperiment(fmi2Component c, fmi2Boolean toleranceDefined, fmi2Real tolerance,
                               fmi2Real startTime, fmi2Boolean stopTimeDefined, fmi2Real stopTime) {
    Model *m = c;
    (void)stopTimeDefined; (void)stopTime;
    if (toleranceDefined && !(tolerance > 0 && tolerance < 1)) return fail(m, "tolerance must be in (0, 1)");
    m->rtol = toleranceDefined ? tolerance : DEFAULT_RTOL;
    m->s.time = startTime;
    return fmi2OK;
}

fmi2Status fmi2EnterInitializationMode(fmi2Component c) { (void)c; return fmi2OK; }

fmi2Status fmi2ExitInitializationMode(fmi2Component c) {
    Model *m = c;
    double t = m->s.time;
    start(m);
    m->s.time = t;
    return fmi2OK;
}

fmi2Status fmi2Terminate(fmi2Component c) { (void)c; return fmi2OK; }

fmi2Status fmi2Reset(fmi2Component c) {
    Model *m = c;
    memcpy(m->p, defaults, sizeof defaults);
    m->rtol = DEFAULT_RTOL;
    start(m);
    return fmi2OK;
}

fmi2Status fmi2GetReal(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, fmi2Real value[]) {
    Model *m = c;
    for (size_t i = 0; i < nvr; i++) {
        if (vr[i] < N_PARAMETERS) value[i] = m->p[vr[i]];
        else if (vr[i] == vr_x) value[i] = m->s.y[0];
        else if (vr[i] == vr_ise) value[i] = m->s.y[2];
        else if (vr[i] == vr_rtol) value[i] = m->rtol;
        else return fail(m, "fmi2GetReal: not a Real variable");
    }
    return fmi2OK;
}

fmi2Status fmi2GetInteger(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, fmi2Integer value[]) {
    Model *m = c;
    for (size_t i = 0; i < nvr; i++) {
        if (vr[i] != vr_steps) return fail(m, "fmi2GetInteger: not an Integer variable");
        value[i] = m->s.steps;
    }
    return fmi2OK;
}

fmi2Status fmi2SetReal(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, const fmi2Real value[]) {
    Model *m = c;
    for (size_t i = 0; i < nvr; i++) {
        if (vr[i] >= N_PARAMETERS) return fail(m, "fmi2SetReal: only parameters can be set");
        m->p[vr[i]] = value[i];
    }
    return fmi2OK;
}

static void rates(const Model *m, const double y[3], double dy[3]) {
    dy[0] = y[1];
    dy[1] = -(m->p[vr_c] * y[1] + m->p[vr_k] * y[0]) / m->p[vr_m];
    dy[2] = y[0] * y[0];
}

fmi2Status fmi2DoStep(fmi2Component c, fmi2Real t, fmi2Real h, fmi2Boolean noSetFMUStatePriorToCurrentPoint) {
    Model *m = c;
    State *s = &m->s;
    (void)noSetFMUStatePriorToCurrentPoint;
    if (fabs(t - s->time) > 1e-9 * fmax(1.0, fabs(t))) return fail(m, "fmi2DoStep: not where the last step ended");
    if (!(h > 0)) return fail(m, "fmi2DoStep: step size must be > 0");
    double end = t + h, atol = 1e-3 * m->rtol;
    if (m->h <= 0) m->h = 1e-3 * m->rtol; /* a small first step, grown by the controller */
    int taken = 0;
    while (s->time < end) {
        if (++taken > MAX_STEPS) return fail(m, "fmi2DoStep: too much work (more internal steps than MAX_STEPS)");
        double dt = fmin(m->h, end - s->time), k1[3], k2[3], k3[3], k4[3], z[3], y3[3];
        rates(m, s->y, k1);
        for (int i = 0; i < 3; i++) z[i] = s->y[i] + dt / 2 * k1[i];
        rates(m, z, k2);
        for (int i = 0; i < 3; i++) z[i] = s->y[i] + 3 * dt / 4 * k2[i];
        rates(m, z, k3);
        for (int i = 0; i < 3; i++) y3[i] = s->y[i] + dt * (2 * k1[i] + 3 * k2[i] + 4 * k3[i]) / 9;
        rates(m, y3, k4);
        double norm = 0.0;
        for (int i = 0; i < 3; i++) {
            double e = dt * (-5 * k1[i] / 72 + k2[i] / 12 + k3[i] / 9 - k4[i] / 8);
            norm = fmax(norm, fabs(e) / (atol + m->rtol * fmax(fabs(s->y[i]), fabs(y3[i]))));
        }
        double grow = norm > 0 ? 0.9 * pow(norm, -1.0 / 3.0) : 5.0;
        if (norm <= 1.0) {
            memcpy(s->y, y3, sizeof y3);
            s->time = (end - s->time - dt) <= 1e-12 * fmax(1.0, fabs(end)) ? end : s->time + dt;
            s->steps++;
        }
        m->h = dt * fmin(5.0, fmax(0.2, grow));
    }
    return fmi2OK;
}

fmi2Status fmi2GetFMUstate(fmi2Component c, fmi2FMUstate *FMUstate) {
    State *saved = *FMUstate ? *FMUstate : malloc(sizeof(State));
    if (!saved) return fail(c, "fmi2GetFMUstate: out of memory");
    *saved = ((Model *)c)->s;
    *FMUstate = saved;
    return fmi2OK;
}

fmi2Status fmi2SetFMUstate(fmi2Component c, fmi2FMUstate FMUstate) {
    if (!FMUstate) return fail(c, "fmi2SetFMUstate: no state");
    ((Model *)c)->s = *(State *)FMUstate;
    return fmi2OK;
}

fmi2Status fmi2FreeFMUstate(fmi2Component c, fmi2FMUstate *FMUstate) {
    (void)c;
    free(*FMUstate);
    *FMUstate = NULL;
    return fmi2OK;
}

fmi2Status fmi2GetStatus(fmi2Component c, const fmi2StatusKind s, fmi2Status *value) {
    (void)c; (void)s; *value = fmi2OK;
    return fmi2OK;
}

fmi2Status fmi2GetRealStatus(fmi2Component c, const fmi2StatusKind s, fmi2Real *value) {
    if (s != fmi2LastSuccessfulTime) return fmi2Discard;
    *value = ((Model *)c)->s.time;
    return fmi2OK;
}
