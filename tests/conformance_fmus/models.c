/*
 * Small FMI 2.0 co-simulation FMUs for the conformance tests, written for them (in the
 * spirit of the Modelica Reference FMUs, no code of theirs). One model per build,
 * chosen with -DMODEL=n; -DDEFECT=n builds a copy with exactly one defect:
 *
 *   MODEL 1 Decay       x' = -k·x by explicit Euler in steps of at most 0.01 s
 *   MODEL 2 Passthrough y = u for a Real, an Integer and a Boolean (direct feedthrough)
 *   MODEL 3 Resource    y = the number in resources/value.txt, read at instantiation
 *   MODEL 4 Countdown   n = number of whole 0.1 s periods; at t = 0.5 s the FMU ends the
 *                       simulation (fmi2Discard, fmi2Terminated true)
 *   MODEL 5 Switch      y = 0 before t = 0.3 s, 1 from then on (a time event inside steps)
 *   MODEL 6 Wide        y_i = u_i for 300 Reals (direct feedthrough; no table of fixed size)
 *
 *   DEFECT 1 fmi2Reset does nothing        5 fmi2DoStep ignores the communication point
 *   DEFECT 2 fmi2SetFMUstate restores nothing  6 k is 2 % off
 *   DEFECT 3 negative steps accepted       7 fmi2GetFMUstate answers OK (capability false)
 *   DEFECT 4 fmi2DoStep in any state       8 (model description) a hidden dependency
 *   hostile ones: 9 fmi2DoStep never returns  10 fmi2Instantiate ends the process (exit 0)
 *   11 fmi2Instantiate leaves a helper process holding the host's output open for 10 min
 *   12 fmi2DoStep in 'instantiated' crashes (a sequence FMI 2.0 leaves undefined)
 */
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <sys/prctl.h>
#include <unistd.h>

#include "fmi2Functions.h"

#ifndef DEFECT
#define DEFECT 0
#endif

enum { INSTANTIATED = 1, INITIALIZATION = 2, STEP_COMPLETE = 4, TERMINATED = 8 };
#define ANY (INSTANTIATED | INITIALIZATION | STEP_COMPLETE | TERMINATED)
#if MODEL == 6
#define WIDE 300
#define N (2 * WIDE)
#else
#define N 4
#endif

typedef struct {
    double time, x, k, x0, reals[N];
    int integers[N], booleans[N];
    int terminated;
} Values;

typedef struct {
    int state;
    double stop;
    int stop_defined;
    Values v;
    fmi2CallbackFunctions callbacks;
    char name[256];
    double resource;
} Instance;

static void say(Instance *m, fmi2Status status, const char *message)
{
    if (m->callbacks.logger)
        m->callbacks.logger(m->callbacks.componentEnvironment, m->name, status, "logError", "%s", message);
}

static int allowed(Instance *m, int states, const char *function)
{
    if (!m)
        return 0;
    if (m->state & states)
        return 1;
    char text[200];
    snprintf(text, sizeof text, "%s: not allowed in this state", function);
    say(m, fmi2Error, text);
    return 0;
}

#define CHECK(states, name) \
    Instance *m = (Instance *)c; \
    if (!allowed(m, states, name)) \
        return fmi2Error;

static void reset_values(Instance *m)
{
    memset(&m->v, 0, sizeof m->v);
    m->v.k = 1.0;
    m->v.x0 = 1.0;
    m->v.x = 1.0;
#if MODEL == 3
    m->v.reals[0] = m->resource;
#elif MODEL == 6
    for (int i = 0; i < WIDE; i++)
        m->v.reals[i] = 0.5 * (i + 1);
#endif
}

static void outputs(Instance *m)
{
#if MODEL == 2
    m->v.reals[1] = m->v.reals[0];
    m->v.integers[1] = m->v.integers[0];
    m->v.booleans[1] = m->v.booleans[0];
#elif MODEL == 6
    for (int i = 0; i < WIDE; i++)
        m->v.reals[WIDE + i] = m->v.reals[i];
#elif MODEL == 4
    m->v.integers[0] = (int)floor(m->v.time / 0.1 + 1e-9);
#elif MODEL == 5
    m->v.reals[0] = m->v.time >= 0.3 - 1e-12 ? 1.0 : 0.0;
#endif
}

const char *fmi2GetTypesPlatform(void) { return fmi2TypesPlatform; }
const char *fmi2GetVersion(void) { return fmi2Version; }

fmi2Status fmi2SetDebugLogging(fmi2Component c, fmi2Boolean on, size_t n, const fmi2String categories[])
{
    (void)on; (void)n; (void)categories;
    CHECK(ANY, "fmi2SetDebugLogging")
    return fmi2OK;
}

fmi2Component fmi2Instantiate(fmi2String name, fmi2Type type, fmi2String guid, fmi2String resources,
                              const fmi2CallbackFunctions *callbacks, fmi2Boolean visible, fmi2Boolean logging)
{
    (void)visible; (void)logging;
#if DEFECT == 10
    exit(0);
#elif DEFECT == 11
    if (fork() == 0) {
        prctl(PR_SET_NAME, "fmurig-helper");   /* the name the test looks for */
        sleep(600);
        _exit(0);
    }
#endif
    if (type != fmi2CoSimulation || !guid || strcmp(guid, GUID))
        return NULL;
    Instance *m = calloc(1, sizeof *m);
    if (!m)
        return NULL;
    if (callbacks)
        m->callbacks = *callbacks;
    snprintf(m->name, sizeof m->name, "%s", name ? name : "");
#if MODEL == 3
    /* the resource location is a file URI: decode its percent escapes */
    char path[4096], *out = path;
    const char *in = resources && !strncmp(resources, "file://", 7) ? resources + 7 : resources ? resources : ".";
    while (*in && out < path + sizeof path - 16) {
        unsigned byte;
        if (in[0] == '%' && sscanf(in + 1, "%2x", &byte) == 1) {
            *out++ = (char)byte;
            in += 3;
        } else {
            *out++ = *in++;
        }
    }
    strcpy(out, "/value.txt");
    FILE *file = fopen(path, "r");
    if (!file || fscanf(file, "%lf", &m->resource) != 1) {
        say(m, fmi2Error, "cannot read resources/value.txt");
        if (file)
            fclose(file);
        free(m);
        return NULL;
    }
    fclose(file);
#else
    (void)resources;
#endif
    m->state = INSTANTIATED;
    reset_values(m);
    return m;
}

void fmi2FreeInstance(fmi2Component c) { free(c); }

fmi2Status fmi2SetupExperiment(fmi2Component c, fmi2Boolean tolerance_defined, fmi2Real tolerance,
                               fmi2Real start, fmi2Boolean stop_defined, fmi2Real stop)
{
    (void)tolerance_defined; (void)tolerance;
    CHECK(INSTANTIATED, "fmi2SetupExperiment")
    if (!isfinite(start))
        return fmi2Error;
    m->v.time = start;
    m->stop_defined = stop_defined;
    m->stop = stop;
    return fmi2OK;
}

fmi2Status fmi2EnterInitializationMode(fmi2Component c)
{
    CHECK(INSTANTIATED, "fmi2EnterInitializationMode")
    m->state = INITIALIZATION;
    return fmi2OK;
}

fmi2Status fmi2ExitInitializationMode(fmi2Component c)
{
    CHECK(INITIALIZATION, "fmi2ExitInitializationMode")
    m->v.x = m->v.x0;
    outputs(m);
    m->state = STEP_COMPLETE;
    return fmi2OK;
}

fmi2Status fmi2Terminate(fmi2Component c)
{
    CHECK(STEP_COMPLETE, "fmi2Terminate")
    m->state = TERMINATED;
    return fmi2OK;
}

fmi2Status fmi2Reset(fmi2Component c)
{
    CHECK(ANY, "fmi2Reset")
#if DEFECT != 1
    m->state = INSTANTIATED;
    reset_values(m);
#endif
    return fmi2OK;
}

#define GETTER(T, NAME, FIELD, EXTRA)                                                       \
    fmi2Status NAME(fmi2Component c, const fmi2ValueReference vr[], size_t n, T value[]) \
    {                                                                                       \
        CHECK(INITIALIZATION | STEP_COMPLETE | TERMINATED, #NAME)                           \
        if (n && (!vr || !value))                                                           \
            return fmi2Error;                                                               \
        outputs(m);                                                                         \
        for (size_t i = 0; i < n; i++) {                                                    \
            if (vr[i] >= N + EXTRA)                                                         \
                return fmi2Error;                                                           \
            value[i] = FIELD;                                                               \
        }                                                                                   \
        return fmi2OK;                                                                      \
    }

#if MODEL == 1
#define REAL_VALUE (vr[i] == 0 ? m->v.x : vr[i] == 1 ? m->v.k : vr[i] == 2 ? m->v.x0 : 0.0)
#else
#define REAL_VALUE m->v.reals[vr[i]]
#endif
GETTER(fmi2Real, fmi2GetReal, REAL_VALUE, 0)
GETTER(fmi2Integer, fmi2GetInteger, m->v.integers[vr[i]], 0)
GETTER(fmi2Boolean, fmi2GetBoolean, m->v.booleans[vr[i]], 0)

fmi2Status fmi2GetString(fmi2Component c, const fmi2ValueReference vr[], size_t n, fmi2String value[])
{
    (void)vr; (void)value;
    CHECK(INITIALIZATION | STEP_COMPLETE | TERMINATED, "fmi2GetString")
    return n ? fmi2Error : fmi2OK;
}

fmi2Status fmi2SetReal(fmi2Component c, const fmi2ValueReference vr[], size_t n, const fmi2Real value[])
{
    CHECK(INSTANTIATED | INITIALIZATION | STEP_COMPLETE, "fmi2SetReal")
    if (n && (!vr || !value))
        return fmi2Error;
    for (size_t i = 0; i < n; i++) {
#if MODEL == 1
        if (vr[i] == 0 || vr[i] > 2 || m->state == STEP_COMPLETE)
            return fmi2Error;      /* x is an output; k and x0 are fixed parameters */
        if (vr[i] == 1)
            m->v.k = value[i];
        else
            m->v.x0 = value[i];
#elif MODEL == 6
        if (vr[i] >= WIDE)
            return fmi2Error;
        m->v.reals[vr[i]] = value[i];
#else
        if (vr[i] != 0)
            return fmi2Error;
        m->v.reals[0] = value[i];
#endif
    }
    return fmi2OK;
}

fmi2Status fmi2SetInteger(fmi2Component c, const fmi2ValueReference vr[], size_t n, const fmi2Integer value[])
{
    CHECK(INSTANTIATED | INITIALIZATION | STEP_COMPLETE, "fmi2SetInteger")
    for (size_t i = 0; i < n; i++) {
        if (MODEL != 2 || vr[i] != 0)
            return fmi2Error;
        m->v.integers[0] = value[i];
    }
    return fmi2OK;
}

fmi2Status fmi2SetBoolean(fmi2Component c, const fmi2ValueReference vr[], size_t n, const fmi2Boolean value[])
{
    CHECK(INSTANTIATED | INITIALIZATION | STEP_COMPLETE, "fmi2SetBoolean")
    for (size_t i = 0; i < n; i++) {
        if (MODEL != 2 || vr[i] != 0)
            return fmi2Error;
        m->v.booleans[0] = value[i] != fmi2False;
    }
    return fmi2OK;
}

fmi2Status fmi2SetString(fmi2Component c, const fmi2ValueReference vr[], size_t n, const fmi2String value[])
{
    (void)vr; (void)value;
    CHECK(INSTANTIATED | INITIALIZATION | STEP_COMPLETE, "fmi2SetString")
    return n ? fmi2Error : fmi2OK;
}

/* -- FMU state: a copy of the values ------------------------------------------------ */
fmi2Status fmi2GetFMUstate(fmi2Component c, fmi2FMUstate *state)
{
    CHECK(ANY, "fmi2GetFMUstate")
#if MODEL == 1 && DEFECT != 7
    if (!state)
        return fmi2Error;
    if (!*state)
        *state = malloc(sizeof(Values) + sizeof(int));
    memcpy(*state, &m->v, sizeof(Values));
    memcpy((char *)*state + sizeof(Values), &m->state, sizeof(int));
    return fmi2OK;
#elif DEFECT == 7
    (void)state;
    return fmi2OK;
#else
    (void)state;
    say(m, fmi2Error, "fmi2GetFMUstate: canGetAndSetFMUstate is false");
    return fmi2Error;
#endif
}

fmi2Status fmi2SetFMUstate(fmi2Component c, fmi2FMUstate state)
{
    CHECK(ANY, "fmi2SetFMUstate")
    if (!state || MODEL != 1)
        return fmi2Error;
#if DEFECT != 2
    memcpy(&m->v, state, sizeof(Values));
    memcpy(&m->state, (char *)state + sizeof(Values), sizeof(int));
#endif
    return fmi2OK;
}

fmi2Status fmi2FreeFMUstate(fmi2Component c, fmi2FMUstate *state)
{
    CHECK(ANY, "fmi2FreeFMUstate")
    if (state) {
        free(*state);
        *state = NULL;
    }
    return fmi2OK;
}

fmi2Status fmi2SerializedFMUstateSize(fmi2Component c, fmi2FMUstate state, size_t *size)
{
    CHECK(ANY, "fmi2SerializedFMUstateSize")
    if (!state || !size || MODEL != 1)
        return fmi2Error;
    *size = sizeof(Values) + sizeof(int);
    return fmi2OK;
}

fmi2Status fmi2SerializeFMUstate(fmi2Component c, fmi2FMUstate state, fmi2Byte bytes[], size_t size)
{
    CHECK(ANY, "fmi2SerializeFMUstate")
    if (!state || !bytes || size < sizeof(Values) + sizeof(int) || MODEL != 1)
        return fmi2Error;
    memcpy(bytes, state, sizeof(Values) + sizeof(int));
    return fmi2OK;
}

fmi2Status fmi2DeSerializeFMUstate(fmi2Component c, const fmi2Byte bytes[], size_t size, fmi2FMUstate *state)
{
    CHECK(ANY, "fmi2DeSerializeFMUstate")
    if (!bytes || !state || size != sizeof(Values) + sizeof(int) || MODEL != 1)
        return fmi2Error;
    if (!*state)
        *state = malloc(size);
    memcpy(*state, bytes, size);
    return fmi2OK;
}

fmi2Status fmi2GetDirectionalDerivative(fmi2Component c, const fmi2ValueReference u[], size_t nu,
                                        const fmi2ValueReference z[], size_t nz, const fmi2Real dv[], fmi2Real dz[])
{
    (void)c; (void)u; (void)nu; (void)z; (void)nz; (void)dv; (void)dz;
    return fmi2Error;
}

fmi2Status fmi2SetRealInputDerivatives(fmi2Component c, const fmi2ValueReference vr[], size_t n,
                                       const fmi2Integer order[], const fmi2Real value[])
{
    (void)c; (void)vr; (void)n; (void)order; (void)value;
    return fmi2Error;
}

fmi2Status fmi2GetRealOutputDerivatives(fmi2Component c, const fmi2ValueReference vr[], size_t n,
                                        const fmi2Integer order[], fmi2Real value[])
{
    (void)c; (void)vr; (void)n; (void)order; (void)value;
    return fmi2Error;
}

/* -- stepping ---------------------------------------------------------------------- */
fmi2Status fmi2DoStep(fmi2Component c, fmi2Real t, fmi2Real h, fmi2Boolean no_prior)
{
    (void)no_prior;
#if DEFECT == 4
    CHECK(ANY, "fmi2DoStep")
#elif DEFECT == 12
    if (c && ((Instance *)c)->state == INSTANTIATED)
        *(volatile int *)0 = 1;
    CHECK(STEP_COMPLETE, "fmi2DoStep")
#else
    CHECK(STEP_COMPLETE, "fmi2DoStep")
#endif
#if DEFECT != 5
    if (!isfinite(t) || fabs(t - m->v.time) > 1e-9 * fmax(1.0, fabs(t))) {
        say(m, fmi2Error, "fmi2DoStep: the communication point is not the FMU's time");
        return fmi2Error;
    }
#endif
#if DEFECT != 3
    if (!(h > 0.0)) {
        say(m, fmi2Error, "fmi2DoStep: the step size must be > 0");
        return fmi2Error;
    }
#endif
    double end = t + h;
#if DEFECT == 9
    for (volatile int spin = 1; spin;)
        ;
#endif
#if MODEL == 1
    double k = DEFECT == 6 ? 1.02 * m->v.k : m->v.k;
    while (m->v.time < end - 1e-12) {
        double dt = fmin(0.01, end - m->v.time);
        m->v.x -= dt * k * m->v.x;
        m->v.time += dt;
    }
#elif MODEL == 4
    if (end >= 0.5 - 1e-12) {
        m->v.time = 0.5;
        outputs(m);
        m->v.terminated = 1;
        return fmi2Discard;
    }
#endif
    m->v.time = end;
    outputs(m);
    return fmi2OK;
}

fmi2Status fmi2CancelStep(fmi2Component c)
{
    CHECK(0, "fmi2CancelStep")
    return fmi2Error;
}

fmi2Status fmi2GetStatus(fmi2Component c, const fmi2StatusKind s, fmi2Status *value)
{
    (void)s; (void)value;
    CHECK(STEP_COMPLETE | TERMINATED, "fmi2GetStatus")
    return fmi2Discard;
}

fmi2Status fmi2GetRealStatus(fmi2Component c, const fmi2StatusKind s, fmi2Real *value)
{
    CHECK(STEP_COMPLETE | TERMINATED, "fmi2GetRealStatus")
    if (s != fmi2LastSuccessfulTime || !value)
        return fmi2Discard;
    *value = m->v.time;
    return fmi2OK;
}

fmi2Status fmi2GetIntegerStatus(fmi2Component c, const fmi2StatusKind s, fmi2Integer *value)
{
    (void)s; (void)value;
    CHECK(STEP_COMPLETE | TERMINATED, "fmi2GetIntegerStatus")
    return fmi2Discard;
}

fmi2Status fmi2GetBooleanStatus(fmi2Component c, const fmi2StatusKind s, fmi2Boolean *value)
{
    CHECK(STEP_COMPLETE | TERMINATED, "fmi2GetBooleanStatus")
    if (s != fmi2Terminated || !value)
        return fmi2Discard;
    *value = m->v.terminated ? fmi2True : fmi2False;
    return fmi2OK;
}

fmi2Status fmi2GetStringStatus(fmi2Component c, const fmi2StatusKind s, fmi2String *value)
{
    (void)s; (void)value;
    CHECK(STEP_COMPLETE | TERMINATED, "fmi2GetStringStatus")
    return fmi2Discard;
}
