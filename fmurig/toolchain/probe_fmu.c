/*
 * The probe: a plain C FMI 2.0 co-simulation FMU (no Python) for measuring and checking
 * hosts. Its step only keeps its CPU busy for the parameter `busy` seconds of wall time
 * (0: it returns at once), so a host running it shows its own cost per communication step
 * with steps as short or as long as a real FMU's (benchmarks/export.py); with `warn` set
 * every step answers fmi2Warning. One Real output `t` holds the time. Built by
 * fmurig/toolchain/probe.py.
 */
#include <stdlib.h>
#include <time.h>

#include "fmi2Functions.h"

static double now_seen, busy;
static int warn;

static double wall(void)
{
    struct timespec ts;
    clock_gettime(CLOCK_MONOTONIC, &ts);
    return ts.tv_sec + 1e-9 * ts.tv_nsec;
}

const char *fmi2GetTypesPlatform(void) { return fmi2TypesPlatform; }
const char *fmi2GetVersion(void) { return fmi2Version; }
fmi2Component fmi2Instantiate(fmi2String name, fmi2Type type, fmi2String guid, fmi2String location,
                              const fmi2CallbackFunctions *functions, fmi2Boolean visible, fmi2Boolean logging)
{
    (void)name; (void)type; (void)guid; (void)location; (void)functions; (void)visible; (void)logging;
    return &now_seen;
}
void fmi2FreeInstance(fmi2Component c) { (void)c; }
fmi2Status fmi2SetDebugLogging(fmi2Component c, fmi2Boolean on, size_t n, const fmi2String k[])
{ (void)c; (void)on; (void)n; (void)k; return fmi2OK; }
fmi2Status fmi2SetupExperiment(fmi2Component c, fmi2Boolean td, fmi2Real tol, fmi2Real start, fmi2Boolean sd, fmi2Real stop)
{ (void)c; (void)td; (void)tol; (void)sd; (void)stop; now_seen = start; return fmi2OK; }
fmi2Status fmi2EnterInitializationMode(fmi2Component c) { (void)c; return fmi2OK; }
fmi2Status fmi2ExitInitializationMode(fmi2Component c) { (void)c; return fmi2OK; }
fmi2Status fmi2Terminate(fmi2Component c) { (void)c; return fmi2OK; }
fmi2Status fmi2Reset(fmi2Component c) { (void)c; return fmi2OK; }
fmi2Status fmi2GetReal(fmi2Component c, const fmi2ValueReference vr[], size_t n, fmi2Real v[])
{
    (void)c;
    for (size_t i = 0; i < n; i++)
        v[i] = vr[i] == 0 ? now_seen : busy;
    return fmi2OK;
}
fmi2Status fmi2SetReal(fmi2Component c, const fmi2ValueReference vr[], size_t n, const fmi2Real v[])
{
    (void)c;
    for (size_t i = 0; i < n; i++)
        if (vr[i] == 1)
            busy = v[i];
    return fmi2OK;
}
fmi2Status fmi2SetBoolean(fmi2Component c, const fmi2ValueReference vr[], size_t n, const fmi2Boolean v[])
{
    (void)c;
    for (size_t i = 0; i < n; i++)
        if (vr[i] == 2)
            warn = v[i] != fmi2False;
    return fmi2OK;
}
fmi2Status fmi2DoStep(fmi2Component c, fmi2Real t, fmi2Real h, fmi2Boolean no_prior)
{
    (void)c;
    (void)no_prior;
    for (double until = wall() + busy; wall() < until;)
        ;
    now_seen = t + h;
    return warn ? fmi2Warning : fmi2OK;
}

#define NOTHING_TO_DO(name, ...) fmi2Status name(fmi2Component c, __VA_ARGS__) { (void)c; return fmi2OK; }
#define UNSUPPORTED(name, ...) fmi2Status name(fmi2Component c, __VA_ARGS__) { (void)c; return fmi2Error; }
#pragma GCC diagnostic ignored "-Wunused-parameter"
NOTHING_TO_DO(fmi2GetInteger, const fmi2ValueReference vr[], size_t n, fmi2Integer v[])
NOTHING_TO_DO(fmi2GetBoolean, const fmi2ValueReference vr[], size_t n, fmi2Boolean v[])
NOTHING_TO_DO(fmi2GetString, const fmi2ValueReference vr[], size_t n, fmi2String v[])
NOTHING_TO_DO(fmi2SetInteger, const fmi2ValueReference vr[], size_t n, const fmi2Integer v[])
NOTHING_TO_DO(fmi2SetString, const fmi2ValueReference vr[], size_t n, const fmi2String v[])
UNSUPPORTED(fmi2GetFMUstate, fmi2FMUstate *s)
UNSUPPORTED(fmi2SetFMUstate, fmi2FMUstate s)
UNSUPPORTED(fmi2FreeFMUstate, fmi2FMUstate *s)
UNSUPPORTED(fmi2SerializedFMUstateSize, fmi2FMUstate s, size_t *n)
UNSUPPORTED(fmi2SerializeFMUstate, fmi2FMUstate s, fmi2Byte b[], size_t n)
UNSUPPORTED(fmi2DeSerializeFMUstate, const fmi2Byte b[], size_t n, fmi2FMUstate *s)
UNSUPPORTED(fmi2GetDirectionalDerivative, const fmi2ValueReference u[], size_t nu, const fmi2ValueReference z[],
            size_t nz, const fmi2Real dv[], fmi2Real dz[])
UNSUPPORTED(fmi2SetRealInputDerivatives, const fmi2ValueReference vr[], size_t n, const fmi2Integer o[],
            const fmi2Real v[])
UNSUPPORTED(fmi2GetRealOutputDerivatives, const fmi2ValueReference vr[], size_t n, const fmi2Integer o[], fmi2Real v[])
fmi2Status fmi2CancelStep(fmi2Component c) { (void)c; return fmi2Error; }
UNSUPPORTED(fmi2GetStatus, const fmi2StatusKind k, fmi2Status *v)
UNSUPPORTED(fmi2GetRealStatus, const fmi2StatusKind k, fmi2Real *v)
UNSUPPORTED(fmi2GetIntegerStatus, const fmi2StatusKind k, fmi2Integer *v)
UNSUPPORTED(fmi2GetBooleanStatus, const fmi2StatusKind k, fmi2Boolean *v)
UNSUPPORTED(fmi2GetStringStatus, const fmi2StatusKind k, fmi2String *v)
