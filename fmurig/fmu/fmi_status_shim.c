/*
 * FMI 2.0 status shim for pythonfmu FMUs.
 *
 * pythonfmu 0.7.0 reports every Python exception as fmi2Fatal (and destroys the
 * Python instance) and a refused doStep as fmi2Discard, so a Python slave cannot
 * answer fmi2Error; it also drops every message, errors included, unless debug
 * logging is on. This library is the FMU's binary: it forwards every FMI call to
 * the pythonfmu library shipped next to it, keeps that library's logging always
 * on, and
 *   - returns fmi2Error from any call during which the slave logged an error, and
 *     fmi2Warning from one that logged a warning and succeeded;
 *   - passes warnings and errors to the host always, other messages only when
 *     the host enabled debug logging (for the categories it named, if any).
 * The model code signals a recoverable error by logging it, never by raising.
 *
 * The fast path into the slave is fast_path.h's and fast_io.h's; starting a Python in a host that has
 * none, python_start.h's (both included here once: one translation unit, one binary).
 *
 * fmi2Instantiate also checks its arguments: the GUID must be this FMU's (FMU_GUID)
 * and the resource location must hold this FMU's resources (its entry module,
 * ENTRY_MODULE, named in slavemodule.txt); otherwise it logs why and returns NULL.
 */
#define _GNU_SOURCE
#include <ctype.h>
#include <dirent.h>
#include <dlfcn.h>
#include <errno.h>
#include <fcntl.h>
#include <limits.h>
#include <math.h>
#include <poll.h>
#include <pthread.h>
#include <signal.h>
#include <spawn.h>
#include <stdarg.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <sys/file.h>
#include <sys/stat.h>
#include <sys/wait.h>
#include <time.h>
#include <unistd.h>
#include <wchar.h>

#include "fmi2Functions.h"
#include "file_uri.h"
#include "fmi_bindings.h"
#include "fmi_message.h"
#include "fmi_states.h"
#include "fmu_state.h"

#if !defined(INNER_LIBRARY) || !defined(FMU_GUID) || !defined(ENTRY_MODULE) || !defined(BUILD_PYTHON)
#error "INNER_LIBRARY, FMU_GUID, ENTRY_MODULE and BUILD_PYTHON must be defined"
#endif

extern char **environ;

#define MAX_CATEGORIES 16

typedef struct PyObjectOpaque PyObject;

typedef struct {
    fmi2Component inner;
    PyObject *slave, *log_queue, *do_step;   /* fast path, or NULL */
    PyObject *set[3], *get[3];               /* bound set_/get_real, _integer, _boolean */
    struct FastIO *io;                       /* inputs written, outputs kept (fast_io.h), or NULL */
    int state;                               /* fmi_states.h */
    double time;                             /* the FMU's time: the next communication point */
    char name[256];
    fmi2CallbackFunctions host;
    fmi2CallbackFunctions own;
    int error_logged, warning_logged;   /* the slave logged at that status during this call */
    int debug_logging;
    size_t n_categories;
    char categories[MAX_CATEGORIES][64];
} Wrapper;

static Fmi2Binding api;   /* the pythonfmu library's functions (fmi_bindings.h) */

static pthread_once_t load_once = PTHREAD_ONCE_INIT;
static char load_error[4096];

/* every function of the co-simulation interface, which the shim forwards */
#define REQUIRE(name)                                                         \
    if (!api.name) {                                                          \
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
    fmi2_bind(lib, &api);
    REQUIRE(GetTypesPlatform) REQUIRE(GetVersion) REQUIRE(SetDebugLogging)
    REQUIRE(Instantiate) REQUIRE(FreeInstance) REQUIRE(SetupExperiment)
    REQUIRE(EnterInitializationMode) REQUIRE(ExitInitializationMode) REQUIRE(Terminate)
    REQUIRE(Reset) REQUIRE(GetReal) REQUIRE(GetInteger) REQUIRE(GetBoolean) REQUIRE(GetString)
    REQUIRE(SetReal) REQUIRE(SetInteger) REQUIRE(SetBoolean) REQUIRE(SetString)
    REQUIRE(GetFMUstate) REQUIRE(SetFMUstate) REQUIRE(FreeFMUstate)
    REQUIRE(SerializedFMUstateSize) REQUIRE(SerializeFMUstate) REQUIRE(DeSerializeFMUstate)
    REQUIRE(GetDirectionalDerivative) REQUIRE(SetRealInputDerivatives)
    REQUIRE(GetRealOutputDerivatives) REQUIRE(DoStep) REQUIRE(CancelStep) REQUIRE(GetStatus)
    REQUIRE(GetRealStatus) REQUIRE(GetIntegerStatus) REQUIRE(GetBooleanStatus)
    REQUIRE(GetStringStatus)
    release_python_state = (void (*)(void))dlsym(lib, "finalizePythonInterpreter");
    if (release_python_state)
        atexit(release_inner_python_state);
}

#include "python_start.h"

/* -- the arguments of fmi2Instantiate ------------------------------------------ */
/* The folder holds this FMU's resources: slavemodule.txt names its entry module. */
static int holds_own_resources(const char *folder)
{
    char path[PATH_MAX + 32], text[256] = "";
    snprintf(path, sizeof path, "%s/slavemodule.txt", folder);
    FILE *file = fopen(path, "r");
    if (!file)
        return 0;
    size_t length = fread(text, 1, sizeof text - 1, file);
    fclose(file);
    text[length] = '\0';
    text[strcspn(text, "\r\n")] = '\0';
    return strcmp(text, ENTRY_MODULE) == 0;
}

static fmi2Component refuse(const fmi2CallbackFunctions *functions, fmi2String instance,
                            const char *format, ...)
{
    char text[4096];
    va_list args;
    va_start(args, format);
    vsnprintf(text, sizeof text, format, args);
    va_end(args);
    if (functions && functions->logger)
        functions->logger(functions->componentEnvironment, instance ? instance : "", fmi2Error,
                          "logStatusError", text);
    return NULL;
}

static void relay_logger(fmi2ComponentEnvironment env, fmi2String instance,
                         fmi2Status status, fmi2String category,
                         fmi2String message, ...)
{
    Wrapper *w = (Wrapper *)env;
    if (status == fmi2Error || status == fmi2Fatal)
        w->error_logged = 1;
    else if (status == fmi2Warning)
        w->warning_logged = 1;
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
    FORMAT_MESSAGE(text, message);
    w->host.logger(w->host.componentEnvironment, instance, status, category, text);
}

#include "fast_path.h"

/* -- the state machine ------------------------------------------------------------ */
static void say(Wrapper *w, fmi2Status status, const char *format, ...)
{
    va_list args;
    va_start(args, format);
    send_message(&w->host, w->name, status, format, args);
    va_end(args);
}

/* The call `function` is allowed in the instance's state (fmi_states.h); logged if not. */
static int allowed(Wrapper *w, const char *function, int mask)
{
    if (!w)
        return 0;
    if (w->state & mask)
        return 1;
    say(w, fmi2Error, "%s: not allowed in the state '%s' (FMI 2.0 co-simulation state machine)",
        function, fmi_state_name(w->state));
    return 0;
}

/* A host passing n values with a NULL array gets fmi2Error, not a crash. */
static int arguments_given(Wrapper *w, const char *function, size_t n, const void *vr, const void *v)
{
    if (n == 0 || (vr && v))
        return 1;
    say(w, fmi2Error, "%s: %zu values asked with a NULL array", function, n);
    return 0;
}

static fmi2Status settle(Wrapper *w, fmi2Status status)
{
    w->state = fmi_state_after(w->state, status);
    return status;
}

/* A call during which the slave logged an error answers fmi2Error (and moves the instance
   to the error state); one during which it logged a warning, and that answered fmi2OK,
   answers fmi2Warning (FMI 2.0.4 §2.1.3: the message explains it). */
static fmi2Status logged_status(const Wrapper *w, fmi2Status status)
{
    if (w->error_logged && status < fmi2Error)
        return fmi2Error;
    if (w->warning_logged && status == fmi2OK)
        return fmi2Warning;
    return status;
}

#define GUARDED(function, mask, call)                                         \
    Wrapper *w = (Wrapper *)c;                                                \
    if (!allowed(w, function, mask))                                          \
        return fmi2Error;                                                     \
    if (!arguments_given(w, function, n, vr, v))                              \
        return fmi2Error;                                                     \
    w->error_logged = w->warning_logged = 0;                                                      \
    fmi2Status status = (call);                                               \
    status = logged_status(w, status);                                        \
    return settle(w, status);

/* Run `call` guarded; on success (fmi2OK or fmi2Warning) move to `next`. */
static fmi2Status transition(Wrapper *w, fmi2Status status, int next)
{
    status = logged_status(w, status);
    if (status <= fmi2Warning)
        w->state = next;
    return settle(w, status);
}

/* -- FMU state ---------------------------------------------------------------------- */
static SavedState *saved_state(Wrapper *w, const char *function, fmi2FMUstate s)
{
    SavedState *state = saved_state_of(s);
    if (!state)
        say(w, fmi2Error, "%s: the FMU state is not one this FMU made", function);
    return state;
}

static int without_fast_path(Wrapper *w, const char *function)
{
    if (w->slave)
        return 0;
    say(w, fmi2Error, "%s: the FMU's Python slave is not reachable from the shim, so its state "
        "cannot be taken or restored", function);
    return 1;
}

/* slave.fmu_state() into `into` (its old bytes replaced). */
static fmi2Status take_state(Wrapper *w, SavedState *into)
{
    flush_inputs(w);
    int gil = enter_python();
    PyObject *method = py.Object_GetAttrString(w->slave, "fmu_state");
    PyObject *result = method ? py.Object_CallFunctionObjArgs(method, NULL) : NULL;
    char *data = NULL;
    long length = 0;
    fmi2Status status = fmi2OK;
    if (result && py.Bytes_AsStringAndSize(result, &data, &length) == 0) {
        unsigned char *copy = malloc(length > 0 ? (size_t)length : 1);
        if (copy) {
            memcpy(copy, data, (size_t)length);
            free(into->bytes);
            into->bytes = copy;
            into->size = (size_t)length;
        } else {
            status = fmi2Error;
        }
    }
    RELEASE(result, method);
    status = finish_fast_call(w, "fmi2GetFMUstate", status);
    leave_python(gil);
    return status;
}

static fmi2Status give_state(Wrapper *w, const SavedState *from)
{
    int gil = enter_python();
    PyObject *method = py.Object_GetAttrString(w->slave, "restore_fmu_state");
    PyObject *data = py.Bytes_FromStringAndSize((const char *)from->bytes, (long)from->size);
    PyObject *result = method && data ? py.Object_CallFunctionObjArgs(method, data, NULL) : NULL;
    fmi2Status status = result && py.Object_IsTrue(result) > 0 ? fmi2OK : fmi2Error;
    RELEASE(result, data, method);
    status = finish_fast_call(w, "fmi2SetFMUstate", status);
    leave_python(gil);
    return status;
}

/* -- the FMI functions ---------------------------------------------------------------- */
const char *fmi2GetTypesPlatform(void) { return fmi2TypesPlatform; }
const char *fmi2GetVersion(void) { return fmi2Version; }

/* pythonfmu turns every "%20" of the location into a space: a folder whose own name holds
   "%20" is handed over as a descriptor of it (/proc/self/fd/N), opened once per folder
   and kept while the process lives, since Python keeps importing from it. */
static pthread_mutex_t folders_lock = PTHREAD_MUTEX_INITIALIZER;
static struct Opened { struct Opened *next; int fd; char folder[]; } *opened;

static int inner_location(const char *folder, char *location, size_t size)
{
    if (!strstr(folder, "%20"))
        return snprintf(location, size, "file://%s", folder) < (int)size;
    pthread_mutex_lock(&folders_lock);
    struct Opened *o = opened;
    while (o && strcmp(o->folder, folder))
        o = o->next;
    if (!o && (o = malloc(sizeof *o + strlen(folder) + 1))) {
        o->fd = open(folder, O_RDONLY | O_DIRECTORY | O_CLOEXEC);
        strcpy(o->folder, folder);
        o->next = opened;
        if (o->fd >= 0) {
            opened = o;
        } else {
            free(o);
            o = NULL;
        }
    }
    int fd = o ? o->fd : -1;
    pthread_mutex_unlock(&folders_lock);
    return fd >= 0 && snprintf(location, size, "file:///proc/self/fd/%d", fd) < (int)size;
}

fmi2Component fmi2Instantiate(fmi2String instanceName, fmi2Type fmuType,
                              fmi2String fmuGUID, fmi2String fmuResourceLocation,
                              const fmi2CallbackFunctions *functions,
                              fmi2Boolean visible, fmi2Boolean loggingOn)
{
    if (!functions)
        return NULL;
    if (!instanceName || !*instanceName)
        return refuse(functions, "", "fmi2Instantiate: the instance needs a name");
    if (fmuType != fmi2CoSimulation)
        return refuse(functions, instanceName, "fmi2Instantiate: this FMU supports co-simulation only");
    if (!fmuGUID || strcmp(fmuGUID, FMU_GUID) != 0)
        return refuse(functions, instanceName, "fmi2Instantiate: GUID '%s' is not this FMU's (%s)",
                      fmuGUID ? fmuGUID : "(null)", FMU_GUID);
    char folder[PATH_MAX];
    if (!fmuResourceLocation || !resource_folder(fmuResourceLocation, folder, sizeof folder))
        return refuse(functions, instanceName, "fmi2Instantiate: resource location '%s' is not a "
                      "file URI", fmuResourceLocation ? fmuResourceLocation : "(null)");
    if (!holds_own_resources(folder))
        return refuse(functions, instanceName, "fmi2Instantiate: resource location '%s' does not "
                      "hold this FMU's resources (%s/slavemodule.txt naming %s)",
                      fmuResourceLocation, folder, ENTRY_MODULE);
    if (!python_resources[0])   /* a standalone FMU's own runtime is found in its resources */
        snprintf(python_resources, sizeof python_resources, "%s", folder);
    pthread_once(&python_once, start_python);
    if (!python_ready)
        return refuse(functions, instanceName, "fmi2Instantiate: no usable Python found. This FMU "
                      "needs a CPython 3.10 or newer with its shared library (libpython3.x.so); "
                      "tried: %s. Set FMURIG_PYTHON to a python executable or a libpython3.x.so "
                      "file.", python_tried);
    if (loggingOn == fmi2True && functions->logger)
        functions->logger(functions->componentEnvironment, instanceName ? instanceName : "", fmi2OK,
                          "logAll", "fmi2Instantiate: %s", python_started);
    add_own_stdlib(folder);
    pthread_once(&load_once, load_inner);
    if (load_error[0])
        return refuse(functions, instanceName, "fmi2Instantiate: %s", load_error);
    char location[PATH_MAX + 32];
    if (!inner_location(folder, location, sizeof location))
        return refuse(functions, instanceName, "fmi2Instantiate: cannot open the resource folder %s: %s",
                      folder, strerror(errno));
    Wrapper *w = calloc(1, sizeof *w);
    if (!w)
        return NULL;
    w->host = *functions;
    w->own = *functions;
    w->own.logger = relay_logger;
    w->own.componentEnvironment = w;
    w->debug_logging = loggingOn == fmi2True;
    w->state = INSTANTIATED;
    w->inner = api.Instantiate(instanceName, fmuType, fmuGUID, location, &w->own, visible, fmi2True);
    if (!w->inner) {
        free(w);
        return NULL;
    }
    snprintf(w->name, sizeof w->name, "%s", instanceName ? instanceName : "");
    take_fast_path(w, w->name);
    return w;
}

static void drop_fast_path(Wrapper *w)
{
    if (w->slave && py.IsInitialized()) {
        int gil = enter_python();
        release_fast_path(w);
        leave_python(gil);
    }
}

void fmi2FreeInstance(fmi2Component c)
{
    Wrapper *w = (Wrapper *)c;
    if (!w)
        return;
    drop_fast_path(w);
    api.FreeInstance(w->inner);
    free(w);
}

fmi2Status fmi2SetDebugLogging(fmi2Component c, fmi2Boolean on, size_t n, const fmi2String cats[])
{
    Wrapper *w = (Wrapper *)c;
    if (!allowed(w, "fmi2SetDebugLogging", MASK_fmi2SetDebugLogging))
        return fmi2Error;
    if (n > MAX_CATEGORIES)
        n = MAX_CATEGORIES;
    w->debug_logging = on == fmi2True;
    w->n_categories = on == fmi2True && cats ? n : 0;
    for (size_t i = 0; i < w->n_categories; i++)
        snprintf(w->categories[i], sizeof w->categories[i], "%s", cats[i] ? cats[i] : "");
    w->error_logged = w->warning_logged = 0;
    fmi2Status status = api.SetDebugLogging(w->inner, fmi2True, 0, NULL);
    return settle(w, logged_status(w, status));
}

fmi2Status fmi2SetupExperiment(fmi2Component c, fmi2Boolean td, fmi2Real tol, fmi2Real t0, fmi2Boolean sd, fmi2Real t1)
{
    Wrapper *w = (Wrapper *)c;
    if (!allowed(w, "fmi2SetupExperiment", MASK_fmi2SetupExperiment))
        return fmi2Error;
    forget_values(w);
    if (!isfinite(t0) || (sd == fmi2True && !(t1 >= t0))) {
        say(w, fmi2Error, "fmi2SetupExperiment: the start time %g s must be finite and the stop time "
            "%g s not before it", t0, t1);
        return fmi2Error;
    }
    w->error_logged = w->warning_logged = 0;
    fmi2Status status = api.SetupExperiment(w->inner, td, tol, t0, sd, t1);
    if (status <= fmi2Warning && !w->error_logged)
        w->time = t0;
    return transition(w, status, INSTANTIATED);
}

fmi2Status fmi2EnterInitializationMode(fmi2Component c)
{
    Wrapper *w = (Wrapper *)c;
    if (!allowed(w, "fmi2EnterInitializationMode", MASK_fmi2EnterInitializationMode))
        return fmi2Error;
    forget_values(w);
    w->error_logged = w->warning_logged = 0;
    return transition(w, api.EnterInitializationMode(w->inner), INITIALIZATION_MODE);
}

fmi2Status fmi2ExitInitializationMode(fmi2Component c)
{
    Wrapper *w = (Wrapper *)c;
    if (!allowed(w, "fmi2ExitInitializationMode", MASK_fmi2ExitInitializationMode))
        return fmi2Error;
    forget_values(w);
    w->error_logged = w->warning_logged = 0;
    return transition(w, api.ExitInitializationMode(w->inner), STEP_COMPLETE);
}

fmi2Status fmi2Terminate(fmi2Component c)
{
    Wrapper *w = (Wrapper *)c;
    if (!allowed(w, "fmi2Terminate", MASK_fmi2Terminate))
        return fmi2Error;
    forget_values(w);
    w->error_logged = w->warning_logged = 0;
    return transition(w, api.Terminate(w->inner), TERMINATED);
}

/* pythonfmu's reset makes a new Python slave from the class, as fmi2Instantiate did: the
   fast path moves to it, and the instance is back in the state 'instantiated'. */
fmi2Status fmi2Reset(fmi2Component c)
{
    Wrapper *w = (Wrapper *)c;
    if (!allowed(w, "fmi2Reset", MASK_fmi2Reset))
        return fmi2Error;
    drop_fast_path(w);
    w->error_logged = w->warning_logged = 0;
    fmi2Status status = api.Reset(w->inner);
    take_fast_path(w, w->name);
    w->time = 0.0;
    return transition(w, status, INSTANTIATED);
}

fmi2Status fmi2GetReal(fmi2Component c, const fmi2ValueReference vr[], size_t n, fmi2Real v[])
{ GUARDED("fmi2GetReal", MASK_fmi2GetValues, w->slave ? fast_get(w, REAL, vr, n, v) : api.GetReal(w->inner, vr, n, v)) }
fmi2Status fmi2GetInteger(fmi2Component c, const fmi2ValueReference vr[], size_t n, fmi2Integer v[])
{ GUARDED("fmi2GetInteger", MASK_fmi2GetValues, w->slave ? fast_get(w, INTEGER, vr, n, v) : api.GetInteger(w->inner, vr, n, v)) }
fmi2Status fmi2GetBoolean(fmi2Component c, const fmi2ValueReference vr[], size_t n, fmi2Boolean v[])
{ GUARDED("fmi2GetBoolean", MASK_fmi2GetValues, w->slave ? fast_get(w, BOOLEAN, vr, n, v) : api.GetBoolean(w->inner, vr, n, v)) }
fmi2Status fmi2GetString(fmi2Component c, const fmi2ValueReference vr[], size_t n, fmi2String v[])
{ GUARDED("fmi2GetString", MASK_fmi2GetValues, (flush_inputs(w), api.GetString(w->inner, vr, n, v))) }
fmi2Status fmi2SetReal(fmi2Component c, const fmi2ValueReference vr[], size_t n, const fmi2Real v[])
{ GUARDED("fmi2SetReal", MASK_fmi2SetValues, w->slave ? fast_set(w, REAL, vr, n, v) : api.SetReal(w->inner, vr, n, v)) }
fmi2Status fmi2SetInteger(fmi2Component c, const fmi2ValueReference vr[], size_t n, const fmi2Integer v[])
{ GUARDED("fmi2SetInteger", MASK_fmi2SetValues, w->slave ? fast_set(w, INTEGER, vr, n, v) : api.SetInteger(w->inner, vr, n, v)) }
fmi2Status fmi2SetBoolean(fmi2Component c, const fmi2ValueReference vr[], size_t n, const fmi2Boolean v[])
{ GUARDED("fmi2SetBoolean", MASK_fmi2SetValues, w->slave ? fast_set(w, BOOLEAN, vr, n, v) : api.SetBoolean(w->inner, vr, n, v)) }
fmi2Status fmi2SetString(fmi2Component c, const fmi2ValueReference vr[], size_t n, const fmi2String v[])
{ GUARDED("fmi2SetString", MASK_fmi2SetValues, (forget_values(w), api.SetString(w->inner, vr, n, v))) }

fmi2Status fmi2GetFMUstate(fmi2Component c, fmi2FMUstate *s)
{
    Wrapper *w = (Wrapper *)c;
    if (!allowed(w, "fmi2GetFMUstate", MASK_fmi2GetFMUstate))
        return fmi2Error;
    if (!s) {
        say(w, fmi2Error, "fmi2GetFMUstate: FMUstate is NULL");
        return fmi2Error;
    }
    SavedState *into = *s ? saved_state(w, "fmi2GetFMUstate", *s) : calloc(1, sizeof *into);
    if (!into || without_fast_path(w, "fmi2GetFMUstate")) {
        if (!*s)
            free(into);
        return fmi2Error;
    }
    w->error_logged = w->warning_logged = 0;
    fmi2Status status = take_state(w, into);
    status = logged_status(w, status);
    if (status > fmi2Warning) {
        if (!*s)
            free(into);
        return settle(w, status);
    }
    into->magic = SAVED_STATE_MAGIC;
    into->machine = w->state;
    into->time = w->time;
    *s = into;
    return status;
}

fmi2Status fmi2SetFMUstate(fmi2Component c, fmi2FMUstate s)
{
    Wrapper *w = (Wrapper *)c;
    if (!allowed(w, "fmi2SetFMUstate", MASK_fmi2UseFMUstate))
        return fmi2Error;
    SavedState *from = saved_state(w, "fmi2SetFMUstate", s);
    if (!from || without_fast_path(w, "fmi2SetFMUstate"))
        return fmi2Error;
    w->error_logged = w->warning_logged = 0;
    forget_values(w);
    fmi2Status status = give_state(w, from);
    if (status <= fmi2Warning && !w->error_logged)
        w->time = from->time;
    return transition(w, status, from->machine);
}

/* fmi2FreeFMUstate, fmi2SerializedFMUstateSize, fmi2SerializeFMUstate, fmi2DeSerializeFMUstate */
#define STATE_GUID FMU_GUID
static int state_allowed(fmi2Component c, const char *function)
{
    return allowed((Wrapper *)c, function, MASK_fmi2UseFMUstate);
}

static void state_refused(fmi2Component c, const char *function, const char *why)
{
    say((Wrapper *)c, fmi2Error, "%s: %s", function, why);
}

#include "fmu_state_functions.h"

fmi2Status fmi2GetDirectionalDerivative(fmi2Component c, const fmi2ValueReference u[], size_t nu,
                                        const fmi2ValueReference z[], size_t nz,
                                        const fmi2Real dv[], fmi2Real dz[])
{
    size_t n = 0;
    const void *vr = NULL, *v = NULL;
    GUARDED("fmi2GetDirectionalDerivative", MASK_fmi2GetDirectionalDerivative,
            (flush_inputs(w), api.GetDirectionalDerivative(w->inner, u, nu, z, nz, dv, dz)))
}
fmi2Status fmi2SetRealInputDerivatives(fmi2Component c, const fmi2ValueReference vr[], size_t n,
                                       const fmi2Integer order[], const fmi2Real v[])
{ if (n && !order) v = NULL;
  GUARDED("fmi2SetRealInputDerivatives", MASK_fmi2SetRealInputDerivatives,
          (forget_values(w), api.SetRealInputDerivatives(w->inner, vr, n, order, v))) }
fmi2Status fmi2GetRealOutputDerivatives(fmi2Component c, const fmi2ValueReference vr[], size_t n,
                                        const fmi2Integer order[], fmi2Real v[])
{ if (n && !order) v = NULL;
  GUARDED("fmi2GetRealOutputDerivatives", MASK_fmi2GetRealOutputDerivatives,
          (flush_inputs(w), api.GetRealOutputDerivatives(w->inner, vr, n, order, v))) }

fmi2Status fmi2DoStep(fmi2Component c, fmi2Real t, fmi2Real h, fmi2Boolean no_prior)
{
    Wrapper *w = (Wrapper *)c;
    if (!allowed(w, "fmi2DoStep", MASK_fmi2DoStep))
        return fmi2Error;
    if (!(h > 0.0) || !isfinite(h)) {
        say(w, fmi2Error, "fmi2DoStep: the communication step size %g s must be positive and finite", h);
        return fmi2Error;
    }
    if (!fmi_same_time(t, w->time, h)) {
        say(w, fmi2Error, "fmi2DoStep: the communication point %.17g s is not this FMU's time %.17g s", t,
            w->time);
        return fmi2Error;
    }
    w->error_logged = w->warning_logged = 0;
    fmi2Status status = w->slave ? fast_do_step(w, t, h) : api.DoStep(w->inner, t, h, no_prior);
    status = logged_status(w, status);
    if (status <= fmi2Warning)
        w->time = t + h;
    else if (status == fmi2Discard)
        w->state = STEP_FAILED;
    return settle(w, status);
}

fmi2Status fmi2CancelStep(fmi2Component c)
{
    allowed((Wrapper *)c, "fmi2CancelStep", MASK_fmi2CancelStep);
    return fmi2Error;
}
/* the status functions take one value: n = 1 for the NULL check */
#define STATUS_GUARDED(function, call) { size_t n = 1; const void *vr = &k; GUARDED(function, MASK_fmi2GetStatus, call) }
fmi2Status fmi2GetStatus(fmi2Component c, const fmi2StatusKind k, fmi2Status *v)
STATUS_GUARDED("fmi2GetStatus", api.GetStatus(w->inner, k, v))
fmi2Status fmi2GetRealStatus(fmi2Component c, const fmi2StatusKind k, fmi2Real *v)
{
    Wrapper *w = (Wrapper *)c;
    if (!allowed(w, "fmi2GetRealStatus", MASK_fmi2GetStatus))
        return fmi2Error;
    if (k == fmi2LastSuccessfulTime && v) {
        *v = w->time;
        return fmi2OK;
    }
    say(w, fmi2Error, "fmi2GetRealStatus: only fmi2LastSuccessfulTime is provided");
    return fmi2Error;
}
fmi2Status fmi2GetIntegerStatus(fmi2Component c, const fmi2StatusKind k, fmi2Integer *v)
STATUS_GUARDED("fmi2GetIntegerStatus", api.GetIntegerStatus(w->inner, k, v))
fmi2Status fmi2GetBooleanStatus(fmi2Component c, const fmi2StatusKind k, fmi2Boolean *v)
STATUS_GUARDED("fmi2GetBooleanStatus", api.GetBooleanStatus(w->inner, k, v))
fmi2Status fmi2GetStringStatus(fmi2Component c, const fmi2StatusKind k, fmi2String *v)
STATUS_GUARDED("fmi2GetStringStatus", api.GetStringStatus(w->inner, k, v))
