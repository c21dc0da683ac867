/* A native FMI host for `python -m fmu_src validate`: a C process that does not link
 * libpython, run with an empty environment, as Modelica tools and co-simulation engines run
 * an FMU. It loads the FMU's binary with dlopen and drives it through the FMI C API.
 *
 * usage: host MODE SPEC [SPEC]
 *   SPEC = version,library,resources,token,vr_a_p_absmax,vr_a_v_absmax,vr_k_p,vr_a_p,vr_a_v
 *          (version 2 or 3; resources: FMI 2.0 a file:// URI, FMI 3.0 a path ending in '/')
 *   MODE cs           co-simulation, one or two FMUs: one 3 s step, reset and again; each
 *                     design alone in 0.5 s steps; all instances at once, stepped in turn.
 *                     Prints "<label> <spec> <a_p_absmax> <a_v_absmax>" and the wall time
 *                     of the first 3 s simulation ("seconds single <spec> <s>").
 *   MODE me-fixed     FMI 3.0 Model Exchange, classical RK4 at 1 ms, time events honoured.
 *   MODE me-adaptive  FMI 3.0 Model Exchange, Dormand-Prince 5(4) with error control
 *                     (rtol 1e-9), steps cut at the 1 ms output points and at time events.
 *                     Both ME modes print "me <spec> <max|a_p|> <max|a_v|>" over the output
 *                     points and "steps <spec> <accepted> <rejected> <events>".
 *   MODE outputs      any co-simulation FMU (the validator's generic check):
 *                     SPEC = version,library,resources,token,stop,steps,vr;vr;...,tolerance
 *                     (Float64 outputs; tolerance > 0: handed to the FMU at set-up, as
 *                     fmpy hands the DefaultExperiment's); steps equal doSteps to stop,
 *                     fmiReset, again. Prints
 *                     "out <run> <index> <value>" for run 0 and 1.
 *   MODE outputs-finite SPEC [vr=value]  as outputs, with the strict loggers, every output read
 *                     after every doStep: a NaN is an error (as in OMSimulator). One run, no
 *                     reset; vr=value sets an integer parameter first.
 *   MODE me-outputs   FMI 3.0 Model Exchange of any FMU (SPEC as for outputs, steps unused
 *                     but present): RK4 at 1 ms with time events and fmi3CompletedIntegratorStep,
 *                     every output read at every 1 ms point, a NaN is an error; "out 0 <i> <v>".
 *   MODE refusals     SPEC = version,library,resources,token,vr_V,vr_dt,vr_road,vr_road_file,
 *                     road_file: V = -1, dt = 0.5, a road_file that does not exist, terminate
 *                     in Initialization Mode, each on a fresh instance, with loggers that
 *                     abort on a NULL instance name or category and take an FMI 2.0 message
 *                     as the printf format (OMSimulator's and fmpy's). "refused <case> <status>";
 *                     a third argument (V, dt, road_file, terminate) runs that case only.
 *   MODE accumulate SPEC h   co-simulation in steps of h to 3 s with t += h (OMSimulator's
 *                     time), then with t = k h (fmpy's): "accumulated 0 <a_p_absmax>
 *                     <a_v_absmax>", "counted 0 ...", and each run's last point ("*_end").
 * Every output flag is pre-set to true before each call, so an FMU that leaves one
 * unwritten is caught (an event iteration that never ends stops after MAX_EVENT_ITER).
 * The FMU's log messages go to stderr. Exit status: 0 ok, 2 usage, 3 load, 4 FMI error. */
#define _POSIX_C_SOURCE 200809L
#include <dlfcn.h>
#include <float.h>
#include <math.h>
#include <stdarg.h>
#include <stdbool.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <time.h>

#include "fmi2FunctionTypes.h"
#include "fmi3FunctionTypes.h"

#define T_END 3.0
#define CHUNKS 6
#define K_P_OTHER 105000.0
#define ME_STEP 1e-3
#define MAX_EVENT_ITER 100
#define MAX_STATES 64

typedef struct {
    int version;
    const char *resources, *token;
    unsigned int vr_peaks[2], vr_k_p, vr_signals[2];
    void *lib;
} Spec;

static void fail(const char *fmt, ...) {
    va_list ap;
    va_start(ap, fmt);
    vfprintf(stderr, fmt, ap);
    va_end(ap);
    fputc('\n', stderr);
    exit(4);
}

static void *sym(Spec *s, const char *name) {
    void *f = dlsym(s->lib, name);
    if (!f) {
        fprintf(stderr, "missing symbol %s: %s\n", name, dlerror());
        exit(3);
    }
    return f;
}
#define CALL(s, name) ((name##TYPE *)sym(s, #name))

static void check(int status, const char *what) {
    if (status != 0) fail("%s returned %d", what, status);
}

static void logger2(fmi2ComponentEnvironment env, fmi2String name, fmi2Status status, fmi2String cat,
                    fmi2String msg, ...) {
    (void)env;
    va_list ap;
    va_start(ap, msg);
    fprintf(stderr, "[fmi2 %s %d %s] ", name, status, cat);
    vfprintf(stderr, msg, ap);
    fputc('\n', stderr);
    va_end(ap);
}
static void logger3(fmi3InstanceEnvironment env, fmi3Status status, fmi3String cat, fmi3String msg) {
    (void)env;
    fprintf(stderr, "[fmi3 %d %s] %s\n", status, cat, msg);
}
static unsigned long memory_calls = 0; /* canNotUseMemoryManagementFunctions: must stay 0 */
static void *counting_calloc(size_t n, size_t size) {
    memory_calls++;
    return calloc(n, size);
}
static void counting_free(void *p) {
    if (p) memory_calls++;
    free(p);
}
static const fmi2CallbackFunctions callbacks2 = {logger2, counting_calloc, counting_free, NULL, NULL};

static double now(void) {
    struct timespec ts;
    clock_gettime(CLOCK_MONOTONIC, &ts);
    return ts.tv_sec + 1e-9 * ts.tv_nsec;
}

/* ---- co-simulation (FMI 2.0 and 3.0) ------------------------------------------------ */

static double stop_time = T_END; /* announced at initialization */
static double tolerance = 0.0;   /* > 0: announced at initialization */

static void init(Spec *s, void *c) {
    if (s->version == 2) {
        check(CALL(s, fmi2SetupExperiment)(c, tolerance > 0, tolerance, 0.0, fmi2True, stop_time),
              "fmi2SetupExperiment");
        check(CALL(s, fmi2EnterInitializationMode)(c), "fmi2EnterInitializationMode");
        check(CALL(s, fmi2ExitInitializationMode)(c), "fmi2ExitInitializationMode");
    } else {
        check(CALL(s, fmi3EnterInitializationMode)(c, tolerance > 0, tolerance, 0.0, fmi3True, stop_time),
              "fmi3EnterInitializationMode");
        check(CALL(s, fmi3ExitInitializationMode)(c), "fmi3ExitInitializationMode");
    }
}

static void *start(Spec *s, const char *name, double k_p) {
    void *c;
    if (s->version == 2) {
        c = CALL(s, fmi2Instantiate)(name, fmi2CoSimulation, s->token, s->resources, &callbacks2, fmi2False,
                                     fmi2True);
        if (!c) fail("fmi2Instantiate failed");
        if (k_p > 0) check(CALL(s, fmi2SetReal)(c, &s->vr_k_p, 1, &k_p), "fmi2SetReal");
    } else {
        c = CALL(s, fmi3InstantiateCoSimulation)(name, s->token, s->resources, fmi3False, fmi3True, fmi3False,
                                                 fmi3False, NULL, 0, NULL, logger3, NULL);
        if (!c) fail("fmi3InstantiateCoSimulation failed");
        if (k_p > 0) check(CALL(s, fmi3SetFloat64)(c, &s->vr_k_p, 1, &k_p, 1), "fmi3SetFloat64");
    }
    init(s, c);
    return c;
}

static void step(Spec *s, void *c, double t, double h) {
    if (s->version == 2) {
        check(CALL(s, fmi2DoStep)(c, t, h, fmi2True), "fmi2DoStep");
    } else {
        fmi3Boolean event = true, terminate = true, early = true;
        double last = -1.0;
        check(CALL(s, fmi3DoStep)(c, t, h, fmi3True, &event, &terminate, &early, &last), "fmi3DoStep");
        /* the end of the step within rounding, relative to the step (an FMU that counts its
           time in internal steps reports start + n * dt, one rounding unit off t + h) */
        if (event || terminate || early || fabs(last - (t + h)) > 1e-6 * h + 4 * DBL_EPSILON * fabs(t + h))
            fail("fmi3DoStep: eventHandlingNeeded %d terminateSimulation %d earlyReturn %d lastSuccessfulTime %.17g",
                 event, terminate, early, last);
    }
}

static void get(Spec *s, void *c, const unsigned int *vr, double *v) {
    if (s->version == 2) check(CALL(s, fmi2GetReal)(c, vr, 2, v), "fmi2GetReal");
    else check(CALL(s, fmi3GetFloat64)(c, vr, 2, v, 2), "fmi3GetFloat64");
}

static void report(Spec *s, void *c, const char *label, int index) {
    double v[2];
    get(s, c, s->vr_peaks, v);
    printf("%s %d %.17g %.17g\n", label, index, v[0], v[1]);
    fflush(stdout);
}

static void reset(Spec *s, void *c) {
    if (s->version == 2) check(CALL(s, fmi2Reset)(c), "fmi2Reset");
    else check(CALL(s, fmi3Reset)(c), "fmi3Reset");
    init(s, c);
}

static void stop(Spec *s, void *c) {
    if (s->version == 2) {
        check(CALL(s, fmi2Terminate)(c), "fmi2Terminate");
        CALL(s, fmi2FreeInstance)(c);
    } else {
        check(CALL(s, fmi3Terminate)(c), "fmi3Terminate");
        CALL(s, fmi3FreeInstance)(c);
    }
}

static void cosimulation(Spec *specs, int n) {
    for (int i = 0; i < n; i++) { /* one instance, one step of 3 s; reset; again */
        double t0 = now();
        void *c = start(&specs[i], "single", 0.0);
        step(&specs[i], c, 0.0, T_END);
        double t1 = now();
        report(&specs[i], c, "single", i);
        reset(&specs[i], c);
        double t2 = now();
        step(&specs[i], c, 0.0, T_END);
        double t3 = now();
        report(&specs[i], c, "reset", i);
        printf("seconds first %d %.6f\nseconds rerun %d %.6f\n", i, t1 - t0, i, t3 - t2);
        stop(&specs[i], c);
    }
    for (int i = 0; i < n; i++) /* each design alone, CHUNKS steps of 0.5 s */
        for (int k = 0; k < 2; k++) {
            void *c = start(&specs[i], "solo", k ? K_P_OTHER : 0.0);
            for (int j = 0; j < CHUNKS; j++) step(&specs[i], c, 0.5 * j, 0.5);
            report(&specs[i], c, k ? "solo_kp" : "solo_default", i);
            stop(&specs[i], c);
        }
    void *all[4]; /* all at once: 2 instances per FMU, stepped in turn */
    for (int i = 0; i < n; i++)
        for (int k = 0; k < 2; k++) all[2 * i + k] = start(&specs[i], k ? "kp" : "default", k ? K_P_OTHER : 0.0);
    for (int j = 0; j < CHUNKS; j++)
        for (int m = 2 * n - 1; m >= 0; m--) step(&specs[m / 2], all[m], 0.5 * j, 0.5);
    for (int m = 0; m < 2 * n; m++) {
        report(&specs[m / 2], all[m], m % 2 ? "together_kp" : "together_default", m / 2);
        stop(&specs[m / 2], all[m]);
    }
    printf("memory_callbacks 0 %lu 0\n", memory_calls);
}

/* ---- Model Exchange (FMI 3.0) ------------------------------------------------------ */

typedef struct {
    Spec *s;
    void *c;
    size_t nx;
    bool time_event;
    double next_event;
    long events;
} Me;

/* Event mode until the FMU needs no more updates; every flag pre-set to true. */
static void event_iteration(Me *m) {
    for (int k = 0;; k++) {
        if (k == MAX_EVENT_ITER)
            fail("fmi3UpdateDiscreteStates: discreteStatesNeedUpdate still true after %d iterations at t = 0 "
                 "(the FMU does not write the flag)", MAX_EVENT_ITER);
        fmi3Boolean need = true, terminate = true, nominals = true, values = true, defined = true;
        double next = -1.0;
        check(CALL(m->s, fmi3UpdateDiscreteStates)(m->c, &need, &terminate, &nominals, &values, &defined, &next),
              "fmi3UpdateDiscreteStates");
        if (terminate) fail("fmi3UpdateDiscreteStates: terminateSimulation");
        m->time_event = defined;
        m->next_event = next;
        if (!need) break;
    }
    m->events++;
}

static void derivative(Me *m, double t, const double *x, double *dx) {
    check(CALL(m->s, fmi3SetTime)(m->c, t), "fmi3SetTime");
    check(CALL(m->s, fmi3SetContinuousStates)(m->c, x, m->nx), "fmi3SetContinuousStates");
    check(CALL(m->s, fmi3GetContinuousStateDerivatives)(m->c, dx, m->nx), "fmi3GetContinuousStateDerivatives");
}

static void rk4(Me *m, double t, double h, double *x) {
    double k[4][MAX_STATES], y[MAX_STATES];
    size_t n = m->nx;
    derivative(m, t, x, k[0]);
    for (size_t i = 0; i < n; i++) y[i] = x[i] + 0.5 * h * k[0][i];
    derivative(m, t + 0.5 * h, y, k[1]);
    for (size_t i = 0; i < n; i++) y[i] = x[i] + 0.5 * h * k[1][i];
    derivative(m, t + 0.5 * h, y, k[2]);
    for (size_t i = 0; i < n; i++) y[i] = x[i] + h * k[2][i];
    derivative(m, t + h, y, k[3]);
    for (size_t i = 0; i < n; i++) x[i] += h / 6.0 * (k[0][i] + 2.0 * k[1][i] + 2.0 * k[2][i] + k[3][i]);
}

/* One Dormand-Prince 5(4) attempt from (t, x) over h: x5 and the scaled error norm. */
static double dopri(Me *m, double t, double h, const double *x, double *x5, double rtol, double atol) {
    static const double c[7] = {0, 1.0 / 5, 3.0 / 10, 4.0 / 5, 8.0 / 9, 1, 1};
    static const double a[7][6] = {{0},
                                   {1.0 / 5},
                                   {3.0 / 40, 9.0 / 40},
                                   {44.0 / 45, -56.0 / 15, 32.0 / 9},
                                   {19372.0 / 6561, -25360.0 / 2187, 64448.0 / 6561, -212.0 / 729},
                                   {9017.0 / 3168, -355.0 / 33, 46732.0 / 5247, 49.0 / 176, -5103.0 / 18656},
                                   {35.0 / 384, 0, 500.0 / 1113, 125.0 / 192, -2187.0 / 6784, 11.0 / 84}};
    static const double e[7] = {71.0 / 57600, 0, -71.0 / 16695, 71.0 / 1920, -17253.0 / 339200, 22.0 / 525,
                                -1.0 / 40};
    double k[7][MAX_STATES], y[MAX_STATES];
    size_t n = m->nx;
    for (int s = 0; s < 7; s++) {
        for (size_t i = 0; i < n; i++) {
            double sum = 0.0;
            for (int j = 0; j < s; j++) sum += a[s][j] * k[j][i];
            y[i] = x[i] + h * sum;
        }
        derivative(m, t + c[s] * h, y, k[s]);
    }
    double norm = 0.0;
    for (size_t i = 0; i < n; i++) {
        x5[i] = y[i]; /* stage 7 is evaluated at the 5th-order solution (FSAL) */
        double err = 0.0;
        for (int s = 0; s < 7; s++) err += e[s] * k[s][i];
        double scale = atol + rtol * fmax(fabs(x[i]), fabs(y[i]));
        norm = fmax(norm, fabs(h * err) / scale);
    }
    return norm;
}

static void model_exchange(Spec *s, bool adaptive) {
    Me m = {s, NULL, 0, false, 0.0, 0};
    m.c = CALL(s, fmi3InstantiateModelExchange)("me", s->token, s->resources, fmi3False, fmi3True, NULL, logger3);
    if (!m.c) fail("fmi3InstantiateModelExchange failed");
    init(s, m.c);
    event_iteration(&m);
    check(CALL(s, fmi3EnterContinuousTimeMode)(m.c), "fmi3EnterContinuousTimeMode");
    check(CALL(s, fmi3GetNumberOfContinuousStates)(m.c, &m.nx), "fmi3GetNumberOfContinuousStates");
    if (m.nx == 0 || m.nx > MAX_STATES) fail("fmi3GetNumberOfContinuousStates: %zu", m.nx);
    double x[MAX_STATES], x5[MAX_STATES], v[2], peak[2] = {0.0, 0.0}, t = 0.0, h = ME_STEP;
    check(CALL(s, fmi3GetContinuousStates)(m.c, x, m.nx), "fmi3GetContinuousStates");
    long accepted = 0, rejected = 0;
    int points = (int)llround(T_END / ME_STEP);
    for (int p = 0; p <= points; p++) {
        double target = p * ME_STEP; /* output point: integrate up to it, cut at time events */
        while (t < target - 1e-12) {
            double end = target;
            bool at_event = m.time_event && m.next_event > t + 1e-12 && m.next_event <= end + 1e-12;
            if (at_event) end = m.next_event;
            if (!adaptive) {
                rk4(&m, t, end - t, x);
                accepted++;
                t = end;
            } else {
                double try_h = fmin(h, end - t);
                double err = dopri(&m, t, try_h, x, x5, 1e-9, 1e-12);
                if (err > 1.0) {
                    rejected++;
                    h = try_h * fmax(0.2, 0.9 * pow(err, -0.2));
                    continue;
                }
                accepted++;
                memcpy(x, x5, m.nx * sizeof *x);
                t = (try_h == end - t) ? end : t + try_h;
                h = try_h * fmin(5.0, 0.9 * pow(fmax(err, 1e-10), -0.2));
                if (t < end) continue;
            }
            check(CALL(s, fmi3SetTime)(m.c, t), "fmi3SetTime");
            check(CALL(s, fmi3SetContinuousStates)(m.c, x, m.nx), "fmi3SetContinuousStates");
            fmi3Boolean enter = true, terminate = true;
            check(CALL(s, fmi3CompletedIntegratorStep)(m.c, fmi3True, &enter, &terminate),
                  "fmi3CompletedIntegratorStep");
            if (terminate) fail("fmi3CompletedIntegratorStep: terminateSimulation at t = %g", t);
            if (at_event || enter) {
                get(s, m.c, s->vr_signals, v); /* the left limit, then the right one */
                for (int i = 0; i < 2; i++) peak[i] = fmax(peak[i], fabs(v[i]));
                check(CALL(s, fmi3EnterEventMode)(m.c), "fmi3EnterEventMode");
                event_iteration(&m);
                check(CALL(s, fmi3EnterContinuousTimeMode)(m.c), "fmi3EnterContinuousTimeMode");
                check(CALL(s, fmi3GetContinuousStates)(m.c, x, m.nx), "fmi3GetContinuousStates");
            }
        }
        check(CALL(s, fmi3SetTime)(m.c, t), "fmi3SetTime");
        check(CALL(s, fmi3SetContinuousStates)(m.c, x, m.nx), "fmi3SetContinuousStates");
        get(s, m.c, s->vr_signals, v);
        for (int i = 0; i < 2; i++) peak[i] = fmax(peak[i], fabs(v[i]));
    }
    printf("me 0 %.17g %.17g\nsteps 0 %ld %ld %ld\n", peak[0], peak[1], accepted, rejected, m.events);
    stop(s, m.c);
}

/* SPEC's n comma-separated fields (the last may hold commas no more). */
static void split(const char *text, char **f, int n) {
    char *p = strdup(text);
    for (int k = 0; k < n; k++) {
        f[k] = p;
        p = p ? strchr(p, ',') : NULL;
        if (p) *p++ = 0;
        else if (k < n - 1) {
            fprintf(stderr, "bad SPEC: %s\n", text);
            exit(2);
        }
    }
}

/* ---- any co-simulation FMU --------------------------------------------------------- */

#define MAX_OUTPUTS 4096

static void any_outputs(const char *text) {
    Spec s = {0};
    char *f[8];
    split(text, f, 8);
    s.version = atoi(f[0]);
    s.resources = f[2];
    s.token = f[3];
    stop_time = atof(f[4]);
    tolerance = atof(f[7]);
    int steps = atoi(f[5]);
    static unsigned int vr[MAX_OUTPUTS];
    static double v[MAX_OUTPUTS];
    size_t n = 0;
    for (char *q = f[6]; q && *q && n < MAX_OUTPUTS;) {
        vr[n++] = (unsigned)strtoul(q, &q, 10);
        if (*q == ';') q++;
    }
    s.lib = dlopen(f[1], RTLD_NOW | RTLD_LOCAL);
    if (!s.lib) {
        fprintf(stderr, "dlopen %s: %s\n", f[1], dlerror());
        exit(3);
    }
    void *c = start(&s, "outputs", 0.0);
    for (int run = 0; run < 2; run++) {
        if (run) reset(&s, c);
        for (int j = 0; j < steps; j++) step(&s, c, stop_time * j / steps,
                                      stop_time * (j + 1) / steps - stop_time * j / steps);
        if (s.version == 2) check(CALL((&s), fmi2GetReal)(c, vr, n, v), "fmi2GetReal");
        else check(CALL((&s), fmi3GetFloat64)(c, vr, n, v, n), "fmi3GetFloat64");
        for (size_t i = 0; i < n; i++) printf("out %d %zu %.17g\n", run, i, v[i]);
    }
    stop(&s, c);
}

/* ---- command line ------------------------------------------------------------------ */

static void parse(const char *text, Spec *s) {
    char *f[9];
    split(text, f, 9);
    s->version = atoi(f[0]);
    s->resources = f[2];
    s->token = f[3];
    s->vr_peaks[0] = (unsigned)atoi(f[4]);
    s->vr_peaks[1] = (unsigned)atoi(f[5]);
    s->vr_k_p = (unsigned)atoi(f[6]);
    s->vr_signals[0] = (unsigned)atoi(f[7]);
    s->vr_signals[1] = (unsigned)atoi(f[8]);
    s->lib = dlopen(f[1], RTLD_NOW | RTLD_LOCAL);
    if (!s->lib) {
        fprintf(stderr, "dlopen %s: %s\n", f[1], dlerror());
        exit(3);
    }
}


/* ---- hosts as other tools are (OMSimulator, fmpy) ------------------------------------ */

/* Loggers as strict as OMSimulator's and fmpy's: a NULL instance name or category aborts
 * (OMSimulator builds a std::string from it), and the FMI 2.0 message is the printf format
 * (fmpy and OMSimulator format it with the varargs). */
static void strict_logger2(fmi2ComponentEnvironment env, fmi2String name, fmi2Status status, fmi2String cat,
                           fmi2String msg, ...) {
    (void)env;
    if (!name || !cat || !msg) {
        fprintf(stderr, "strict logger: NULL %s (status %d)\n", !name ? "instanceName" : !cat ? "category" : "message",
                status);
        abort();
    }
    va_list ap;
    va_start(ap, msg);
    fprintf(stderr, "[fmi2 %s %d %s] ", name, status, cat);
    vfprintf(stderr, msg, ap);
    fputc('\n', stderr);
    va_end(ap);
}
static void strict_logger3(fmi3InstanceEnvironment env, fmi3Status status, fmi3String cat, fmi3String msg) {
    (void)env;
    if (!cat || !msg) {
        fprintf(stderr, "strict logger: NULL %s (status %d)\n", !cat ? "category" : "message", status);
        abort();
    }
    fprintf(stderr, "[fmi3 %d %s] %s\n", status, cat, msg);
}
static const fmi2CallbackFunctions strict_callbacks2 = {strict_logger2, calloc, free, NULL, NULL};

static void load(Spec *s, const char *library) {
    s->lib = dlopen(library, RTLD_NOW | RTLD_LOCAL);
    if (!s->lib) {
        fprintf(stderr, "dlopen %s: %s\n", library, dlerror());
        exit(3);
    }
}

static void *strict_instance(Spec *s, const char *name) {
    void *c = s->version == 2
                  ? CALL(s, fmi2Instantiate)(name, fmi2CoSimulation, s->token, s->resources, &strict_callbacks2,
                                             fmi2False, fmi2True)
                  : CALL(s, fmi3InstantiateCoSimulation)(name, s->token, s->resources, fmi3False, fmi3True,
                                                         fmi3False, fmi3False, NULL, 0, NULL, strict_logger3, NULL);
    if (!c) fail("instantiate failed");
    return c;
}

static void release(Spec *s, void *c) {
    if (s->version == 2) CALL(s, fmi2FreeInstance)(c);
    else CALL(s, fmi3FreeInstance)(c);
}

/* Calls the FMU refuses, each on a fresh instance, with the strict loggers. Prints
 * "refused <case> <status>" (the status must be an error, and the host must live) and
 * "road_file <path>", the path set in the road_file case, whose refusal message the
 * strict logger prints through its format: it must come out as set. */
static void refusals(const char *text, const char *only) {
    Spec s = {0};
    char *f[9];
    split(text, f, 9); /* version,library,resources,token,vr_V,vr_dt,vr_road,vr_road_file,road_file */
    s.version = atoi(f[0]);
    s.resources = f[2];
    s.token = f[3];
    unsigned int vr_V = (unsigned)atoi(f[4]), vr_dt = (unsigned)atoi(f[5]), vr_road = (unsigned)atoi(f[6]),
                 vr_file = (unsigned)atoi(f[7]);
    const char *road_file = f[8];
    load(&s, f[1]);
    double bad_V = -1.0, bad_dt = 0.5;
    int status;
    static const char *labels[4] = {"V", "dt", "road_file", "terminate"};
    for (int k = 0; k < 4; k++) {
        if (only && strcmp(only, labels[k])) continue;
        void *c = strict_instance(&s, "refused");
        const char *label = "";
        if (k == 0 || k == 1) { /* a parameter out of its range */
            label = k == 0 ? "V" : "dt";
            unsigned int vr = k == 0 ? vr_V : vr_dt;
            double *v = k == 0 ? &bad_V : &bad_dt;
            status = s.version == 2 ? CALL((&s), fmi2SetReal)(c, &vr, 1, v)
                                    : CALL((&s), fmi3SetFloat64)(c, &vr, 1, v, 1);
        } else if (k == 2) { /* a road file that does not exist: refused at initialization */
            label = "road_file";
            if (s.version == 2) {
                int road = 3;
                check(CALL((&s), fmi2SetInteger)(c, &vr_road, 1, &road), "fmi2SetInteger");
                check(CALL((&s), fmi2SetString)(c, &vr_file, 1, &road_file), "fmi2SetString");
                check(CALL((&s), fmi2SetupExperiment)(c, fmi2False, 0.0, 0.0, fmi2True, T_END), "fmi2SetupExperiment");
                check(CALL((&s), fmi2EnterInitializationMode)(c), "fmi2EnterInitializationMode");
                status = CALL((&s), fmi2ExitInitializationMode)(c);
            } else {
                fmi3Int64 road = 3;
                check(CALL((&s), fmi3SetInt64)(c, &vr_road, 1, &road, 1), "fmi3SetInt64");
                check(CALL((&s), fmi3SetString)(c, &vr_file, 1, &road_file, 1), "fmi3SetString");
                check(CALL((&s), fmi3EnterInitializationMode)(c, fmi3False, 0.0, 0.0, fmi3True, T_END),
                      "fmi3EnterInitializationMode");
                status = CALL((&s), fmi3ExitInitializationMode)(c);
            }
        } else { /* terminate in Initialization Mode */
            label = "terminate";
            if (s.version == 2) {
                check(CALL((&s), fmi2SetupExperiment)(c, fmi2False, 0.0, 0.0, fmi2True, T_END), "fmi2SetupExperiment");
                check(CALL((&s), fmi2EnterInitializationMode)(c), "fmi2EnterInitializationMode");
                status = CALL((&s), fmi2Terminate)(c);
            } else {
                check(CALL((&s), fmi3EnterInitializationMode)(c, fmi3False, 0.0, 0.0, fmi3True, T_END),
                      "fmi3EnterInitializationMode");
                status = CALL((&s), fmi3Terminate)(c);
            }
        }
        printf("refused %s %d\n", label, status);
        fflush(stdout);
        release(&s, c);
    }
    printf("road_file %s\n", road_file);
}

/* SPEC's Float64 value references "vr;vr;..." into vr (at most max); their number. */
static size_t value_references(char *list, unsigned int *vr, size_t max) {
    size_t n = 0;
    for (char *q = list; q && *q && n < max;) {
        vr[n++] = (unsigned)strtoul(q, &q, 10);
        if (*q == ';') q++;
    }
    return n;
}

/* A NaN output is an error, as OMSimulator makes it (it then records no sample at all). */
static void refuse_nan(const unsigned int *vr, const double *v, size_t n, double t) {
    for (size_t i = 0; i < n; i++)
        if (isnan(v[i])) fail("output valueReference %u is NaN at t = %.17g", vr[i], t);
}

/* Co-simulation with accumulated time, as OMSimulator advances it (t += h): prints
 * "accumulated <i> <a_p_absmax> <a_v_absmax>", then the same with counted time
 * (t = k h, as fmpy): "counted <i> ...", and the last communication point of each. */
static void accumulated(Spec *s, double h) {
    for (int counted = 0; counted < 2; counted++) {
        void *c = start(s, "accumulated", 0.0);
        double t = 0.0;
        long k = 0, steps = llround(T_END / h);
        for (; k < steps; k++) {
            step(s, c, t, h);
            t = counted ? (k + 1) * h : t + h;
        }
        report(s, c, counted ? "counted" : "accumulated", 0);
        printf("%s_end 0 %.17g\n", counted ? "counted" : "accumulated", t);
        stop(s, c);
    }
}

/* FMI 3.0 Model Exchange of any FMU, classical RK4 at 1 ms with time events, every listed
 * Float64 output read at every output point and refused if NaN; prints "out 0 <i> <v>"
 * at stop. SPEC = version,library,resources,token,stop,steps,vr;vr;... (steps unused). */
static void me_outputs(const char *text) {
    Spec s = {0};
    char *f[8];
    split(text, f, 8);
    tolerance = atof(f[7]);
    s.version = atoi(f[0]);
    s.resources = f[2];
    s.token = f[3];
    stop_time = atof(f[4]);
    static unsigned int vr[MAX_OUTPUTS];
    static double v[MAX_OUTPUTS];
    size_t n = value_references(f[6], vr, MAX_OUTPUTS);
    if (s.version != 3) fail("me-outputs needs an FMI 3.0 FMU");
    load(&s, f[1]);
    Me m = {&s, NULL, 0, false, 0.0, 0};
    m.c = CALL((&s), fmi3InstantiateModelExchange)("me", s.token, s.resources, fmi3False, fmi3True, NULL,
                                                   strict_logger3);
    if (!m.c) fail("fmi3InstantiateModelExchange failed");
    init(&s, m.c);
    event_iteration(&m);
    check(CALL((&s), fmi3EnterContinuousTimeMode)(m.c), "fmi3EnterContinuousTimeMode");
    check(CALL((&s), fmi3GetNumberOfContinuousStates)(m.c, &m.nx), "fmi3GetNumberOfContinuousStates");
    if (m.nx == 0 || m.nx > MAX_STATES) fail("fmi3GetNumberOfContinuousStates: %zu", m.nx);
    double x[MAX_STATES], t = 0.0;
    check(CALL((&s), fmi3GetContinuousStates)(m.c, x, m.nx), "fmi3GetContinuousStates");
    check(CALL((&s), fmi3GetFloat64)(m.c, vr, n, v, n), "fmi3GetFloat64");
    refuse_nan(vr, v, n, t);
    long points = llround(stop_time / ME_STEP);
    for (long p = 1; p <= points; p++) {
        double target = p * ME_STEP;
        while (t < target - 1e-12) { /* to the output point, cut at a time event */
            bool at_event = m.time_event && m.next_event > t + 1e-12 && m.next_event <= target + 1e-12;
            double end = at_event ? m.next_event : target;
            rk4(&m, t, end - t, x);
            t = end;
            check(CALL((&s), fmi3SetTime)(m.c, t), "fmi3SetTime");
            check(CALL((&s), fmi3SetContinuousStates)(m.c, x, m.nx), "fmi3SetContinuousStates");
            fmi3Boolean enter = true, terminate = true;
            check(CALL((&s), fmi3CompletedIntegratorStep)(m.c, fmi3True, &enter, &terminate),
                  "fmi3CompletedIntegratorStep");
            if (terminate) fail("fmi3CompletedIntegratorStep: terminateSimulation at t = %g", t);
            if (at_event || enter) {
                check(CALL((&s), fmi3EnterEventMode)(m.c), "fmi3EnterEventMode");
                event_iteration(&m);
                check(CALL((&s), fmi3EnterContinuousTimeMode)(m.c), "fmi3EnterContinuousTimeMode");
                check(CALL((&s), fmi3GetContinuousStates)(m.c, x, m.nx), "fmi3GetContinuousStates");
            }
        }
        check(CALL((&s), fmi3GetFloat64)(m.c, vr, n, v, n), "fmi3GetFloat64");
        refuse_nan(vr, v, n, t);
    }
    for (size_t i = 0; i < n; i++) printf("out 0 %zu %.17g\n", i, v[i]);
    stop(&s, m.c);
}

/* Co-simulation of any FMU, every listed Float64 output read after every doStep and refused
 * if NaN; prints "out 0 <i> <v>" at stop. SPEC as for the outputs mode; setting "vr=value"
 * sets an integer parameter (FMI 2.0 Integer, FMI 3.0 Int32) first, if given. */
static void cs_outputs_finite(const char *text, const char *setting) {
    Spec s = {0};
    char *f[8];
    split(text, f, 8);
    tolerance = atof(f[7]);
    s.version = atoi(f[0]);
    s.resources = f[2];
    s.token = f[3];
    stop_time = atof(f[4]);
    int steps = atoi(f[5]);
    static unsigned int vr[MAX_OUTPUTS];
    static double v[MAX_OUTPUTS];
    size_t n = value_references(f[6], vr, MAX_OUTPUTS);
    load(&s, f[1]);
    void *c = strict_instance(&s, "finite");
    if (setting) {
        unsigned int set_vr = (unsigned)strtoul(setting, NULL, 10);
        const char *eq = strchr(setting, '=');
        int value = eq ? atoi(eq + 1) : 0;
        if (!eq) fail("outputs-finite: setting %s must be vr=value", setting);
        if (s.version == 2) check(CALL((&s), fmi2SetInteger)(c, &set_vr, 1, &value), "fmi2SetInteger");
        else {
            fmi3Int32 v32 = value;
            check(CALL((&s), fmi3SetInt32)(c, &set_vr, 1, &v32, 1), "fmi3SetInt32");
        }
    }
    init(&s, c);
    for (int j = 0; j <= steps; j++) {
        if (j) step(&s, c, stop_time * (j - 1) / steps, stop_time * j / steps - stop_time * (j - 1) / steps);
        if (s.version == 2) check(CALL((&s), fmi2GetReal)(c, vr, n, v), "fmi2GetReal");
        else check(CALL((&s), fmi3GetFloat64)(c, vr, n, v, n), "fmi3GetFloat64");
        refuse_nan(vr, v, n, stop_time * j / steps);
    }
    for (size_t i = 0; i < n; i++) printf("out 0 %zu %.17g\n", i, v[i]);
    stop(&s, c);
}

/* The modes above: 1 if argv names one of them (and it ran). */
static int tool_modes(int argc, char **argv) {
    if (argc < 3) return 0;
    if (!strcmp(argv[1], "refusals")) refusals(argv[2], argc > 3 ? argv[3] : NULL);
    else if (!strcmp(argv[1], "me-outputs")) me_outputs(argv[2]);
    else if (!strcmp(argv[1], "outputs-finite")) cs_outputs_finite(argv[2], argc > 3 ? argv[3] : NULL);
    else if (!strcmp(argv[1], "accumulate") && argc == 4) {
        Spec s;
        parse(argv[2], &s);
        accumulated(&s, atof(argv[3]));
    } else return 0;
    return 1;
}

int main(int argc, char **argv) {
    Spec specs[2];
    int n = argc - 2;
    if (tool_modes(argc, argv)) return 0;
    if (argc < 3 || n > 2) {
        fprintf(stderr, "usage: host cs|me-fixed|me-adaptive|outputs SPEC [SPEC]\n");
        return 2;
    }
    if (!strcmp(argv[1], "outputs")) {
        any_outputs(argv[2]);
        return 0;
    }
    for (int i = 0; i < n; i++) parse(argv[i + 2], &specs[i]);
    if (!strcmp(argv[1], "cs")) cosimulation(specs, n);
    else if (!strcmp(argv[1], "me-fixed") && specs[0].version == 3) model_exchange(&specs[0], false);
    else if (!strcmp(argv[1], "me-adaptive") && specs[0].version == 3) model_exchange(&specs[0], true);
    else {
        fprintf(stderr, "unknown mode %s (ME needs an FMI 3.0 SPEC)\n", argv[1]);
        return 2;
    }
    /* No dlclose and no finalization: the FMU's binary releases what it must at exit. */
    return 0;
}
