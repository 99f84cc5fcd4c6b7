/*
 * FMI 2.0 status shim for pythonfmu FMUs.
 *
 * pythonfmu 0.7.0 reports every Python exception as fmi2Fatal (and destroys the
 * Python instance) and a refused doStep as fmi2Discard, so a Python slave cannot
 * answer fmi2Error; it also drops every message, errors included, unless debug
 * logging is on. This library is the FMU's binary: it forwards every FMI call to
 * the pythonfmu library shipped next to it, keeps that library's logging always
 * on, and
 *   - returns fmi2Error from any call during which the slave logged an error;
 *   - passes warnings and errors to the host always, other messages only when
 *     the host enabled debug logging (for the categories it named, if any).
 * The model code signals a recoverable error by logging it, never by raising.
 */
#define _GNU_SOURCE
#include <dlfcn.h>
#include <pthread.h>
#include <stdarg.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "fmi2Functions.h"

#ifndef INNER_LIBRARY
#error "INNER_LIBRARY (file name of the pythonfmu library) must be defined"
#endif

#define MAX_CATEGORIES 16

typedef struct {
    fmi2Component inner;
    fmi2CallbackFunctions host;
    fmi2CallbackFunctions own;
    int error_logged;
    int debug_logging;
    size_t n_categories;
    char categories[MAX_CATEGORIES][64];
} Wrapper;

static struct {
    fmi2GetTypesPlatformTYPE *GetTypesPlatform;
    fmi2GetVersionTYPE *GetVersion;
    fmi2SetDebugLoggingTYPE *SetDebugLogging;
    fmi2InstantiateTYPE *Instantiate;
    fmi2FreeInstanceTYPE *FreeInstance;
    fmi2SetupExperimentTYPE *SetupExperiment;
    fmi2EnterInitializationModeTYPE *EnterInitializationMode;
    fmi2ExitInitializationModeTYPE *ExitInitializationMode;
    fmi2TerminateTYPE *Terminate;
    fmi2ResetTYPE *Reset;
    fmi2GetRealTYPE *GetReal;
    fmi2GetIntegerTYPE *GetInteger;
    fmi2GetBooleanTYPE *GetBoolean;
    fmi2GetStringTYPE *GetString;
    fmi2SetRealTYPE *SetReal;
    fmi2SetIntegerTYPE *SetInteger;
    fmi2SetBooleanTYPE *SetBoolean;
    fmi2SetStringTYPE *SetString;
    fmi2GetFMUstateTYPE *GetFMUstate;
    fmi2SetFMUstateTYPE *SetFMUstate;
    fmi2FreeFMUstateTYPE *FreeFMUstate;
    fmi2SerializedFMUstateSizeTYPE *SerializedFMUstateSize;
    fmi2SerializeFMUstateTYPE *SerializeFMUstate;
    fmi2DeSerializeFMUstateTYPE *DeSerializeFMUstate;
    fmi2GetDirectionalDerivativeTYPE *GetDirectionalDerivative;
    fmi2SetRealInputDerivativesTYPE *SetRealInputDerivatives;
    fmi2GetRealOutputDerivativesTYPE *GetRealOutputDerivatives;
    fmi2DoStepTYPE *DoStep;
    fmi2CancelStepTYPE *CancelStep;
    fmi2GetStatusTYPE *GetStatus;
    fmi2GetRealStatusTYPE *GetRealStatus;
    fmi2GetIntegerStatusTYPE *GetIntegerStatus;
    fmi2GetBooleanStatusTYPE *GetBooleanStatus;
    fmi2GetStringStatusTYPE *GetStringStatus;
} api;

static pthread_once_t load_once = PTHREAD_ONCE_INIT;
static char load_error[4096];

#define BIND(name)                                                            \
    if (!(api.name = (fmi2##name##TYPE *)dlsym(lib, "fmi2" #name))) {         \
        snprintf(load_error, sizeof load_error, "missing fmi2" #name);        \
        return;                                                               \
    }

/*
 * pythonfmu 0.7.0 keeps its interpreter guard in a static shared_ptr and also
 * resets that pointer from a library destructor. At process exit the C++ static
 * destructor runs first (exit handlers precede _dl_fini), so the library
 * destructor then releases a freed control block: a write after free that glibc
 * later reports as heap corruption ("corrupted double-linked list"). Releasing the
 * pointer from an exit handler registered after the library was loaded runs before
 * both, and leaves them an empty pointer to destroy.
 */
static void (*release_python_state)(void);

static void release_inner_python_state(void)
{
    release_python_state();
}

static void load_inner(void)
{
    Dl_info self;
    if (!dladdr((void *)&load_inner, &self) || !self.dli_fname) {
        snprintf(load_error, sizeof load_error, "cannot locate the shim library");
        return;
    }
    char path[4096];
    snprintf(path, sizeof path, "%s", self.dli_fname);
    char *slash = strrchr(path, '/');
    size_t dir_len = slash ? (size_t)(slash - path + 1) : 0;
    snprintf(path + dir_len, sizeof path - dir_len, "%s", INNER_LIBRARY);
    void *lib = dlopen(path, RTLD_NOW | RTLD_LOCAL);
    if (!lib) {
        snprintf(load_error, sizeof load_error, "%s", dlerror());
        return;
    }
    BIND(GetTypesPlatform) BIND(GetVersion) BIND(SetDebugLogging)
    BIND(Instantiate) BIND(FreeInstance) BIND(SetupExperiment)
    BIND(EnterInitializationMode) BIND(ExitInitializationMode) BIND(Terminate)
    BIND(Reset) BIND(GetReal) BIND(GetInteger) BIND(GetBoolean) BIND(GetString)
    BIND(SetReal) BIND(SetInteger) BIND(SetBoolean) BIND(SetString)
    BIND(GetFMUstate) BIND(SetFMUstate) BIND(FreeFMUstate)
    BIND(SerializedFMUstateSize) BIND(SerializeFMUstate) BIND(DeSerializeFMUstate)
    BIND(GetDirectionalDerivative) BIND(SetRealInputDerivatives)
    BIND(GetRealOutputDerivatives) BIND(DoStep) BIND(CancelStep) BIND(GetStatus)
    BIND(GetRealStatus) BIND(GetIntegerStatus) BIND(GetBooleanStatus)
    BIND(GetStringStatus)
    release_python_state = (void (*)(void))dlsym(lib, "finalizePythonInterpreter");
    if (release_python_state)
        atexit(release_inner_python_state);
}

static void relay_logger(fmi2ComponentEnvironment env, fmi2String instance,
                         fmi2Status status, fmi2String category,
                         fmi2String message, ...)
{
    Wrapper *w = (Wrapper *)env;
    if (status == fmi2Error || status == fmi2Fatal)
        w->error_logged = 1;
    if (!w->host.logger)
        return;
    if (status == fmi2OK || status == fmi2Discard) {
        if (!w->debug_logging)
            return;
        if (w->n_categories) {
            size_t i = 0;
            while (i < w->n_categories && strcmp(w->categories[i], category ? category : ""))
                i++;
            if (i == w->n_categories)
                return;
        }
    }
    char text[8192];
    va_list args;
    va_start(args, message);
    vsnprintf(text, sizeof text, message ? message : "", args);
    va_end(args);
    w->host.logger(w->host.componentEnvironment, instance, status, category, text);
}

/* A call during which the slave logged an error answers fmi2Error. */
#define GUARDED(call)                                                         \
    Wrapper *w = (Wrapper *)c;                                                \
    w->error_logged = 0;                                                      \
    fmi2Status status = (call);                                               \
    if (w->error_logged && status < fmi2Error)                                \
        status = fmi2Error;                                                   \
    return status;

const char *fmi2GetTypesPlatform(void) { return fmi2TypesPlatform; }
const char *fmi2GetVersion(void) { return fmi2Version; }

fmi2Component fmi2Instantiate(fmi2String instanceName, fmi2Type fmuType,
                              fmi2String fmuGUID, fmi2String fmuResourceLocation,
                              const fmi2CallbackFunctions *functions,
                              fmi2Boolean visible, fmi2Boolean loggingOn)
{
    pthread_once(&load_once, load_inner);
    if (load_error[0]) {
        if (functions && functions->logger)
            functions->logger(functions->componentEnvironment, instanceName, fmi2Fatal,
                              "logStatusFatal", load_error);
        return NULL;
    }
    Wrapper *w = calloc(1, sizeof *w);
    if (!w)
        return NULL;
    w->host = *functions;
    w->own = *functions;
    w->own.logger = relay_logger;
    w->own.componentEnvironment = w;
    w->debug_logging = loggingOn == fmi2True;
    w->inner = api.Instantiate(instanceName, fmuType, fmuGUID, fmuResourceLocation,
                               &w->own, visible, fmi2True);
    if (!w->inner) {
        free(w);
        return NULL;
    }
    return w;
}

void fmi2FreeInstance(fmi2Component c)
{
    Wrapper *w = (Wrapper *)c;
    if (!w)
        return;
    api.FreeInstance(w->inner);
    free(w);
}

fmi2Status fmi2SetDebugLogging(fmi2Component c, fmi2Boolean on, size_t n, const fmi2String cats[])
{
    Wrapper *w = (Wrapper *)c;
    if (n > MAX_CATEGORIES)
        n = MAX_CATEGORIES;
    w->debug_logging = on == fmi2True;
    w->n_categories = on == fmi2True ? n : 0;
    for (size_t i = 0; i < w->n_categories; i++)
        snprintf(w->categories[i], sizeof w->categories[i], "%s", cats[i] ? cats[i] : "");
    w->error_logged = 0;
    fmi2Status status = api.SetDebugLogging(w->inner, fmi2True, 0, NULL);
    return w->error_logged && status < fmi2Error ? fmi2Error : status;
}
fmi2Status fmi2SetupExperiment(fmi2Component c, fmi2Boolean td, fmi2Real tol, fmi2Real t0, fmi2Boolean sd, fmi2Real t1)
{ GUARDED(api.SetupExperiment(w->inner, td, tol, t0, sd, t1)) }
fmi2Status fmi2EnterInitializationMode(fmi2Component c)
{ GUARDED(api.EnterInitializationMode(w->inner)) }
fmi2Status fmi2ExitInitializationMode(fmi2Component c)
{ GUARDED(api.ExitInitializationMode(w->inner)) }
fmi2Status fmi2Terminate(fmi2Component c)
{ GUARDED(api.Terminate(w->inner)) }
fmi2Status fmi2Reset(fmi2Component c)
{ GUARDED(api.Reset(w->inner)) }
fmi2Status fmi2GetReal(fmi2Component c, const fmi2ValueReference vr[], size_t n, fmi2Real v[])
{ GUARDED(api.GetReal(w->inner, vr, n, v)) }
fmi2Status fmi2GetInteger(fmi2Component c, const fmi2ValueReference vr[], size_t n, fmi2Integer v[])
{ GUARDED(api.GetInteger(w->inner, vr, n, v)) }
fmi2Status fmi2GetBoolean(fmi2Component c, const fmi2ValueReference vr[], size_t n, fmi2Boolean v[])
{ GUARDED(api.GetBoolean(w->inner, vr, n, v)) }
fmi2Status fmi2GetString(fmi2Component c, const fmi2ValueReference vr[], size_t n, fmi2String v[])
{ GUARDED(api.GetString(w->inner, vr, n, v)) }
fmi2Status fmi2SetReal(fmi2Component c, const fmi2ValueReference vr[], size_t n, const fmi2Real v[])
{ GUARDED(api.SetReal(w->inner, vr, n, v)) }
fmi2Status fmi2SetInteger(fmi2Component c, const fmi2ValueReference vr[], size_t n, const fmi2Integer v[])
{ GUARDED(api.SetInteger(w->inner, vr, n, v)) }
fmi2Status fmi2SetBoolean(fmi2Component c, const fmi2ValueReference vr[], size_t n, const fmi2Boolean v[])
{ GUARDED(api.SetBoolean(w->inner, vr, n, v)) }
fmi2Status fmi2SetString(fmi2Component c, const fmi2ValueReference vr[], size_t n, const fmi2String v[])
{ GUARDED(api.SetString(w->inner, vr, n, v)) }
fmi2Status fmi2GetFMUstate(fmi2Component c, fmi2FMUstate *s)
{ GUARDED(api.GetFMUstate(w->inner, s)) }
fmi2Status fmi2SetFMUstate(fmi2Component c, fmi2FMUstate s)
{ GUARDED(api.SetFMUstate(w->inner, s)) }
fmi2Status fmi2FreeFMUstate(fmi2Component c, fmi2FMUstate *s)
{ GUARDED(api.FreeFMUstate(w->inner, s)) }
fmi2Status fmi2SerializedFMUstateSize(fmi2Component c, fmi2FMUstate s, size_t *size)
{ GUARDED(api.SerializedFMUstateSize(w->inner, s, size)) }
fmi2Status fmi2SerializeFMUstate(fmi2Component c, fmi2FMUstate s, fmi2Byte b[], size_t size)
{ GUARDED(api.SerializeFMUstate(w->inner, s, b, size)) }
fmi2Status fmi2DeSerializeFMUstate(fmi2Component c, const fmi2Byte b[], size_t size, fmi2FMUstate *s)
{ GUARDED(api.DeSerializeFMUstate(w->inner, b, size, s)) }
fmi2Status fmi2GetDirectionalDerivative(fmi2Component c, const fmi2ValueReference u[], size_t nu,
                                        const fmi2ValueReference z[], size_t nz,
                                        const fmi2Real dv[], fmi2Real dz[])
{ GUARDED(api.GetDirectionalDerivative(w->inner, u, nu, z, nz, dv, dz)) }
fmi2Status fmi2SetRealInputDerivatives(fmi2Component c, const fmi2ValueReference vr[], size_t n,
                                       const fmi2Integer order[], const fmi2Real v[])
{ GUARDED(api.SetRealInputDerivatives(w->inner, vr, n, order, v)) }
fmi2Status fmi2GetRealOutputDerivatives(fmi2Component c, const fmi2ValueReference vr[], size_t n,
                                        const fmi2Integer order[], fmi2Real v[])
{ GUARDED(api.GetRealOutputDerivatives(w->inner, vr, n, order, v)) }
fmi2Status fmi2DoStep(fmi2Component c, fmi2Real t, fmi2Real h, fmi2Boolean no_prior)
{ GUARDED(api.DoStep(w->inner, t, h, no_prior)) }
fmi2Status fmi2CancelStep(fmi2Component c)
{ GUARDED(api.CancelStep(w->inner)) }
fmi2Status fmi2GetStatus(fmi2Component c, const fmi2StatusKind k, fmi2Status *v)
{ GUARDED(api.GetStatus(w->inner, k, v)) }
fmi2Status fmi2GetRealStatus(fmi2Component c, const fmi2StatusKind k, fmi2Real *v)
{ GUARDED(api.GetRealStatus(w->inner, k, v)) }
fmi2Status fmi2GetIntegerStatus(fmi2Component c, const fmi2StatusKind k, fmi2Integer *v)
{ GUARDED(api.GetIntegerStatus(w->inner, k, v)) }
fmi2Status fmi2GetBooleanStatus(fmi2Component c, const fmi2StatusKind k, fmi2Boolean *v)
{ GUARDED(api.GetBooleanStatus(w->inner, k, v)) }
fmi2Status fmi2GetStringStatus(fmi2Component c, const fmi2StatusKind k, fmi2String *v)
{ GUARDED(api.GetStringStatus(w->inner, k, v)) }
