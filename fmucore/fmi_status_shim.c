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
 * Fast path. pythonfmu's C++ layer costs about 1 µs per call (method looked up by
 * name, a second Python call to collect log messages, ...), as much as a small
 * model's step. fmi2Set/Get of Real, Integer and Boolean and fmi2DoStep therefore
 * call the slave's Python methods directly: fmucore.Slave files each new slave under its thread in
 * the module `_fmurig_slaves` (pythonfmu constructs it on the instantiating thread),
 * the shim takes it from there after instantiation, and messages the slave queued
 * are delivered by pythonfmu's own code (a zero-length fmi2SetReal). The Python C
 * API is looked up in the process at run time; without it, every call is forwarded.
 *
 * A Python for any host. pythonfmu's library leaves the Python C API unresolved, so
 * it loads only into a process that already has a Python (fmpy, libcosimpy). In any
 * other host (a C/C++ FMI tool) fmi2Instantiate first finds a CPython 3.10+ shared
 * library, loads it RTLD_GLOBAL and initializes it with that install's own standard
 * library as its home, before pythonfmu's library is loaded. Discovery, in order:
 * FMURIG_PYTHON (a python executable or a libpython shared library; when set it is
 * the only candidate), the interpreter that built the FMU (BUILD_PYTHON), python3 on
 * PATH, then the sonames libpython3.14 ... 3.10.so.1.0. The interpreter is never
 * finalized: pythonfmu finalizes only an interpreter it started itself, so once one
 * is running, freeing or unloading any FMU leaves the others' Python intact. An
 * executable asked where its library is must answer within FMURIG_PYTHON_TIMEOUT
 * seconds (default 30), or it is stopped and the next candidate tried.
 *
 * fmi2Instantiate also checks its arguments: the GUID must be this FMU's (FMU_GUID)
 * and the resource location must hold this FMU's resources (its entry module,
 * ENTRY_MODULE, named in slavemodule.txt); otherwise it logs why and returns NULL.
 */
#define _GNU_SOURCE
#include <ctype.h>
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

#include "fmi2Functions.h"
#include "file_uri.h"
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

/* -- a Python for hosts that have none ---------------------------------------- */
static pthread_once_t python_once = PTHREAD_ONCE_INIT;
static int python_ready;
static char python_tried[3072];     /* what discovery tried, for the message */
static char python_started[PATH_MAX * 2 + 128];   /* which Python runs, for debug logging */

static void tried(const char *format, ...)
{
    size_t used = strlen(python_tried);
    if (used && used + 3 < sizeof python_tried) {
        strcat(python_tried, "; ");
        used += 2;
    }
    va_list args;
    va_start(args, format);
    vsnprintf(python_tried + used, sizeof python_tried - used, format, args);
    va_end(args);
}

static int is_file(const char *path)
{
    struct stat info;
    return stat(path, &info) == 0 && S_ISREG(info.st_mode);
}

/* A home holds the standard library of CPython 3.`minor`: lib/python3.M/os.py and the
   encodings package, without which Py_Initialize aborts the process. */
static int holds_stdlib(const char *home, int minor)
{
    char path[PATH_MAX + 64];
    snprintf(path, sizeof path, "%s/lib/python3.%d/os.py", home, minor);
    if (!is_file(path))
        return 0;
    snprintf(path, sizeof path, "%s/lib/python3.%d/encodings/__init__.py", home, minor);
    return is_file(path);
}

/* The install a shared library belongs to: the nearest folder above it holding the
   standard library (prefix/lib/libpython3.M.so, or prefix/lib/<multiarch>/...). */
static int home_of_library(const char *library, int minor, char *home, size_t size)
{
    char path[PATH_MAX];
    if (!realpath(library, path))
        return 0;
    for (int level = 0; level < 4; level++) {
        char *slash = strrchr(path, '/');
        if (!slash || slash == path)
            return 0;
        *slash = '\0';
        if (holds_stdlib(path, minor)) {
            snprintf(home, size, "%s", path);
            return 1;
        }
    }
    return 0;
}

static void restore_environment(const char *name, char *saved)
{
    if (saved) {
        setenv(name, saved, 1);
        free(saved);
    } else {
        unsetenv(name);
    }
}

static int start_locked(const char *origin, const char *library, const char *home, int major, int minor,
                        int (*is_initialized)(void), void (*initialize)(int), void *(*save_thread)(void),
                        void *handle);

/* Load `library`, check it is CPython 3.10+ and start it with `home` (found beside the
   library when NULL). `origin` names the candidate in messages. */
static int start_library(const char *origin, const char *library, const char *home)
{
    void *handle = dlopen(library, RTLD_NOW | RTLD_LOCAL);
    if (!handle) {
        tried("%s: %s", origin, dlerror());
        return 0;
    }
    const char *(*get_version)(void) = (const char *(*)(void))dlsym(handle, "Py_GetVersion");
    int (*is_initialized)(void) = (int (*)(void))dlsym(handle, "Py_IsInitialized");
    void (*initialize)(int) = (void (*)(int))dlsym(handle, "Py_InitializeEx");
    void *(*save_thread)(void) = (void *(*)(void))dlsym(handle, "PyEval_SaveThread");
    int major = 0, minor = 0;
    if (!get_version || !is_initialized || !initialize || !save_thread
        || sscanf(get_version(), "%d.%d", &major, &minor) != 2) {
        tried("%s: %s is not a CPython library", origin, library);
        dlclose(handle);
        return 0;
    }
    if (major != 3 || minor < 10) {
        tried("%s: %s is Python %d.%d, 3.10 or newer is needed", origin, library, major, minor);
        dlclose(handle);
        return 0;
    }
    char found[PATH_MAX];
    if (!home) {
        Dl_info info;
        if (!dladdr((void *)get_version, &info) || !info.dli_fname
            || !home_of_library(info.dli_fname, minor, found, sizeof found)) {
            tried("%s: no standard library of Python 3.%d found above %s", origin, minor, library);
            dlclose(handle);
            return 0;
        }
        home = found;
    } else {
        char first[PATH_MAX];
        snprintf(first, sizeof first, "%s", home);
        char *colon = strchr(first, ':');
        if (colon)
            *colon = '\0';
        if (!holds_stdlib(first, minor)) {
            tried("%s: %s holds no standard library of Python 3.%d", origin, first, minor);
            dlclose(handle);
            return 0;
        }
    }
    /* its symbols become the process's, for pythonfmu's library and the fast path */
    if (!dlopen(library, RTLD_NOW | RTLD_GLOBAL | RTLD_NOLOAD | RTLD_NODELETE)) {
        tried("%s: %s", origin, dlerror());
        dlclose(handle);
        return 0;
    }
    /* Every FMU carries its own copy of this code, so two FMUs instantiated at once from
       two threads would both start the interpreter. A lock on the library's file (flock:
       per open file, so it holds between threads too) lets exactly one of them start it. */
    Dl_info where;
    int lock = dladdr((void *)get_version, &where) && where.dli_fname
                   ? open(where.dli_fname, O_RDONLY | O_CLOEXEC) : -1;
    if (lock >= 0)
        while (flock(lock, LOCK_EX) != 0 && errno == EINTR)
            ;
    int started = start_locked(origin, library, home, major, minor, is_initialized, initialize,
                               save_thread, handle);
    if (lock >= 0)
        close(lock);   /* releases the lock */
    return started;
}

static int start_locked(const char *origin, const char *library, const char *home, int major, int minor,
                        int (*is_initialized)(void), void (*initialize)(int), void *(*save_thread)(void),
                        void *handle)
{
    if (!is_initialized()) {
        /* file names in UTF-8 whatever the host's locale (a desktop launcher starts hosts
           without LANG, and the C locale cannot encode 'Área de Trabalho') */
        int *utf8_mode = (int *)dlsym(handle, "Py_UTF8Mode");
        if (utf8_mode)
            *utf8_mode = 1;
        /* the home is passed the one way every version from 3.10 on reads */
        const char *previous = getenv("PYTHONHOME"), *previous_utf8 = getenv("PYTHONUTF8");
        char *saved = previous ? strdup(previous) : NULL, *saved_utf8 = previous_utf8 ? strdup(previous_utf8) : NULL;
        setenv("PYTHONHOME", home, 1);
        setenv("PYTHONUTF8", "1", 1);
        initialize(0);   /* 0: the host keeps its signal handlers */
        restore_environment("PYTHONHOME", saved);
        restore_environment("PYTHONUTF8", saved_utf8);
        if (!is_initialized()) {
            tried("%s: %s did not initialize", origin, library);
            return 0;
        }
        save_thread();   /* release the GIL: every call takes it with PyGILState_Ensure */
        snprintf(python_started, sizeof python_started, "started Python %d.%d from %s (home %s), "
                 "found through %s", major, minor, library, home, origin);
    } else {
        snprintf(python_started, sizeof python_started, "Python %d.%d of %s was running already",
                 major, minor, library);
    }
    return 1;
}

/* Ask a python executable for its version, home and shared library, then start that. */
static const char ASK_PYTHON[] =
    "import os, sys, sysconfig\n"
    "v = sysconfig.get_config_var\n"
    "lib = os.path.join(v('LIBDIR') or '', v('INSTSONAME') or '')\n"
    "print(sys.implementation.name, '%d.%d' % sys.version_info[:2])\n"
    "print(sys.base_prefix if sys.base_prefix == sys.base_exec_prefix\n"
    "      else sys.base_prefix + ':' + sys.base_exec_prefix)\n"
    "print(lib if '.so' in lib and os.path.isfile(lib) else '')\n";

static double monotonic_seconds(void)
{
    struct timespec now;
    clock_gettime(CLOCK_MONOTONIC, &now);
    return (double)now.tv_sec + 1e-9 * (double)now.tv_nsec;
}

/* FMURIG_PYTHON_TIMEOUT in seconds (a positive number), else 30. */
static double answer_timeout(void)
{
    const char *text = getenv("FMURIG_PYTHON_TIMEOUT");
    char *end = NULL;
    double seconds = text ? strtod(text, &end) : 0.0;
    return text && end != text && *end == '\0' && isfinite(seconds) && seconds > 0 ? seconds : 30.0;
}

/* Wait for `child` until `deadline`; 1 with its status in *code (0 when the host's own
   SIGCHLD handling reaped it: judged by the answer then), 0 if it is still running. */
static int reaped_in_time(pid_t child, double deadline, int *code)
{
    for (;;) {
        pid_t done = waitpid(child, code, WNOHANG);
        if (done == child)
            return 1;
        if (done < 0) {
            *code = 0;
            return 1;
        }
        if (monotonic_seconds() > deadline)
            return 0;
        struct timespec pause = {0, 5000000};
        nanosleep(&pause, NULL);
    }
}

static int start_executable(const char *origin, const char *executable)
{
    if (access(executable, X_OK) != 0) {
        tried("%s: %s is not an executable file", origin, executable);
        return 0;
    }
    int out[2];
    if (pipe(out) != 0) {
        tried("%s: no pipe to ask %s", origin, executable);
        return 0;
    }
    posix_spawn_file_actions_t actions;
    posix_spawn_file_actions_init(&actions);
    posix_spawn_file_actions_adddup2(&actions, out[1], STDOUT_FILENO);
    posix_spawn_file_actions_addclose(&actions, out[0]);
    posix_spawn_file_actions_addopen(&actions, STDERR_FILENO, "/dev/null", O_WRONLY, 0);
    char *const argv[] = {(char *)executable, "-I", "-c", (char *)ASK_PYTHON, NULL};
    pid_t child;
    int spawned = posix_spawn(&child, executable, &actions, NULL, argv, environ);
    posix_spawn_file_actions_destroy(&actions);
    close(out[1]);
    char answer[3 * PATH_MAX] = "";
    size_t length = 0;
    ssize_t got;
    const double limit = answer_timeout();
    const double deadline = monotonic_seconds() + limit;
    int late = 0;
    while (spawned == 0 && length + 1 < sizeof answer) {
        struct pollfd ready = {out[0], POLLIN, 0};
        double left = deadline - monotonic_seconds();
        int polled = left > 0 ? poll(&ready, 1, (int)(left * 1000) + 1) : 0;
        if (polled < 0 && errno == EINTR)
            continue;
        if (polled <= 0) {
            late = 1;
            break;
        }
        if ((got = read(out[0], answer + length, sizeof answer - 1 - length)) <= 0)
            break;
        length += (size_t)got;
    }
    answer[length] = '\0';
    close(out[0]);
    int code = -1;
    if (spawned == 0 && !late)
        late = !reaped_in_time(child, deadline, &code);
    if (spawned == 0 && late) {
        kill(child, SIGKILL);
        waitpid(child, NULL, 0);
        tried("%s: %s did not answer within %g s (FMURIG_PYTHON_TIMEOUT)", origin, executable, limit);
        return 0;
    }
    char implementation[32], version[16], home[PATH_MAX] = "", library[PATH_MAX] = "";
    char *home_line = strchr(answer, '\n');
    char *library_line = home_line ? strchr(home_line + 1, '\n') : NULL;
    if (spawned != 0 || code != 0 || !library_line
        || sscanf(answer, "%31s %15s", implementation, version) != 2) {
        tried("%s: %s did not run", origin, executable);
        return 0;
    }
    *library_line = '\0';
    snprintf(home, sizeof home, "%s", home_line + 1);
    snprintf(library, sizeof library, "%.*s", (int)strcspn(library_line + 1, "\n"), library_line + 1);
    if (strcmp(implementation, "cpython") != 0) {
        tried("%s: %s is %s, not CPython", origin, executable, implementation);
        return 0;
    }
    if (!library[0]) {
        tried("%s: %s (Python %s) has no shared library libpython3.x.so", origin, executable, version);
        return 0;
    }
    return start_library(origin, library, home);
}

static int names_library(const char *path)
{
    const char *name = strrchr(path, '/');
    name = name ? name + 1 : path;
    return strncmp(name, "libpython", 9) == 0 || strstr(name, ".so") != NULL;
}

/* The executable `name` in a folder of PATH, as a shell finds it. */
static int on_path(const char *name, char *found, size_t size)
{
    const char *path = getenv("PATH");
    if (!path)
        return 0;
    char copy[8192];
    snprintf(copy, sizeof copy, "%s", path);
    for (char *save = NULL, *dir = strtok_r(copy, ":", &save); dir; dir = strtok_r(NULL, ":", &save)) {
        snprintf(found, size, "%s/%s", *dir ? dir : ".", name);
        if (access(found, X_OK) == 0 && is_file(found))
            return 1;
    }
    return 0;
}

static void find_and_start_python(void);

/* Every FMU carries its own copy of this code: two FMUs instantiated at once from two
   threads would run discovery side by side, one spawning `python -I` (which reads the
   environment) while the other sets PYTHONHOME to start the interpreter — a data race on
   `environ`. A lock on the host's executable (flock: per open file, so it excludes
   threads too; released if the process dies) makes the whole start one at a time. */
static void start_python(void)
{
    int lock = open("/proc/self/exe", O_RDONLY | O_CLOEXEC);
    if (lock >= 0)
        while (flock(lock, LOCK_EX) != 0 && errno == EINTR)
            ;
    find_and_start_python();
    if (lock >= 0)
        close(lock);   /* releases the lock */
}

static void find_and_start_python(void)
{
    int (*is_initialized)(void) = (int (*)(void))dlsym(RTLD_DEFAULT, "Py_IsInitialized");
    if (is_initialized && is_initialized()) {
        python_ready = 1;   /* a Python host: its interpreter runs the FMU */
        snprintf(python_started, sizeof python_started, "the host's Python runs the FMU");
        return;
    }
    if (is_initialized) {
        Dl_info info;   /* the process has a Python that nobody started yet */
        if (dladdr((void *)is_initialized, &info) && info.dli_fname) {
            python_ready = start_library("the Python loaded in this process", info.dli_fname, NULL);
            return;
        }
    }
    const char *chosen = getenv("FMURIG_PYTHON");
    if (chosen && *chosen) {
        char resolved[PATH_MAX];
        if (!strchr(chosen, '/') && !names_library(chosen) && on_path(chosen, resolved, sizeof resolved))
            chosen = resolved;   /* a bare command name, looked up on PATH */
        python_ready = names_library(chosen) ? start_library("FMURIG_PYTHON", chosen, NULL)
                                             : start_executable("FMURIG_PYTHON", chosen);
        return;
    }
    tried("FMURIG_PYTHON: not set");
    if (is_file(BUILD_PYTHON)) {
        if ((python_ready = start_executable("the interpreter that built the FMU", BUILD_PYTHON)))
            return;
    } else {
        tried("the interpreter that built the FMU: %s is gone", BUILD_PYTHON);
    }
    char found[PATH_MAX];
    if (on_path("python3", found, sizeof found)) {
        if ((python_ready = start_executable("python3 on PATH", found)))
            return;
    } else {
        tried("python3 on PATH: none");
    }
    for (int minor = 14; minor >= 10; minor--) {
        char soname[32], origin[48];
        snprintf(soname, sizeof soname, "libpython3.%d.so.1.0", minor);
        snprintf(origin, sizeof origin, "soname %s", soname);
        void *present = dlopen(soname, RTLD_LAZY | RTLD_LOCAL);
        if (!present)
            continue;
        dlclose(present);
        if ((python_ready = start_library(origin, soname, NULL)))
            return;
    }
    tried("sonames libpython3.14 ... 3.10.so.1.0: none loadable");
}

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

/* -- the fast path --------------------------------------------------------- */
static struct {
    int (*GILState_Ensure)(void);
    void (*GILState_Release)(int);
    int (*IsInitialized)(void);
    PyObject *(*Import_ImportModule)(const char *);
    PyObject *(*Object_GetAttrString)(PyObject *, const char *);
    PyObject *(*Object_CallFunctionObjArgs)(PyObject *, ...);
    PyObject *(*Dict_GetItem)(PyObject *, PyObject *);
    int (*Dict_DelItem)(PyObject *, PyObject *);
    PyObject *(*List_New)(long);
    int (*List_SetItem)(PyObject *, long, PyObject *);
    PyObject *(*List_GetItem)(PyObject *, long);
    long (*List_Size)(PyObject *);
    PyObject *(*Long_FromUnsignedLong)(unsigned long);
    PyObject *(*Float_FromDouble)(double);
    PyObject *(*Long_FromLong)(long);
    long (*Long_AsLong)(PyObject *);
    PyObject *(*Bool_FromLong)(long);
    double (*Float_AsDouble)(PyObject *);
    int (*Object_IsTrue)(PyObject *);
    PyObject *(*Err_Occurred)(void);
    void (*Err_Fetch)(PyObject **, PyObject **, PyObject **);
    void (*Err_Clear)(void);
    PyObject *(*Object_Str)(PyObject *);
    const char *(*Unicode_AsUTF8)(PyObject *);
    unsigned long (*Thread_get_thread_ident)(void);
    void (*IncRef)(PyObject *);
    void (*DecRef)(PyObject *);
    PyObject *(*Bytes_FromStringAndSize)(const char *, long);
    int (*Bytes_AsStringAndSize)(PyObject *, char **, long *);
    void *(*GILState_GetThisThreadState)(void);
    void *(*Eval_SaveThread)(void);
} py;
static int py_found;
static pthread_once_t py_once = PTHREAD_ONCE_INIT;

#define PY(field, symbol)                                                     \
    if (!(*(void **)&py.field = dlsym(RTLD_DEFAULT, symbol)))                 \
        return;

static void find_python(void)
{
    PY(GILState_Ensure, "PyGILState_Ensure") PY(GILState_Release, "PyGILState_Release")
    PY(IsInitialized, "Py_IsInitialized") PY(Import_ImportModule, "PyImport_ImportModule")
    PY(Object_GetAttrString, "PyObject_GetAttrString")
    PY(Object_CallFunctionObjArgs, "PyObject_CallFunctionObjArgs")
    PY(Dict_GetItem, "PyDict_GetItem") PY(Dict_DelItem, "PyDict_DelItem")
    PY(List_New, "PyList_New") PY(List_SetItem, "PyList_SetItem")
    PY(List_GetItem, "PyList_GetItem") PY(List_Size, "PyList_Size")
    PY(Long_FromUnsignedLong, "PyLong_FromUnsignedLong") PY(Float_FromDouble, "PyFloat_FromDouble")
    PY(Long_FromLong, "PyLong_FromLong") PY(Long_AsLong, "PyLong_AsLong") PY(Bool_FromLong, "PyBool_FromLong")
    PY(Float_AsDouble, "PyFloat_AsDouble") PY(Object_IsTrue, "PyObject_IsTrue")
    PY(Err_Occurred, "PyErr_Occurred") PY(Err_Fetch, "PyErr_Fetch") PY(Err_Clear, "PyErr_Clear")
    PY(Object_Str, "PyObject_Str") PY(Unicode_AsUTF8, "PyUnicode_AsUTF8")
    PY(Thread_get_thread_ident, "PyThread_get_thread_ident")
    PY(IncRef, "Py_IncRef") PY(DecRef, "Py_DecRef")
    PY(Bytes_FromStringAndSize, "PyBytes_FromStringAndSize")
    PY(Bytes_AsStringAndSize, "PyBytes_AsStringAndSize")
    PY(GILState_GetThisThreadState, "PyGILState_GetThisThreadState")
    PY(Eval_SaveThread, "PyEval_SaveThread")
    py_found = 1;
}

/*
 * The GIL for a call. PyGILState_Ensure on a host thread Python does not know (a C
 * master's worker) creates a thread state and the matching release destroys it: about
 * 0.75 of a small step's cost on every call. Such a thread is therefore given a thread
 * state once, kept (the GIL released) for the thread's life; each call then only takes
 * the GIL. Threads Python knows keep their own. A kept thread state is not deleted when
 * its thread ends: glibc clears Python's own thread-specific key before any destructor
 * could run, so no code may touch the interpreter then; it stays as a few kB of memory.
 */
static __thread int thread_known;

static int enter_python(void)
{
    if (!thread_known) {
        thread_known = 1;
        if (!py.GILState_GetThisThreadState()) {
            py.GILState_Ensure();
            py.Eval_SaveThread();
        }
    }
    return py.GILState_Ensure();
}

static void leave_python(int gil)
{
    py.GILState_Release(gil);
}

/* Drop the references given (NULL ones skipped); GIL held. */
static void release_all(PyObject *const *refs, size_t n)
{
    for (size_t i = 0; i < n; i++)
        if (refs[i])
            py.DecRef(refs[i]);
}
#define RELEASE(...)                                                          \
    do {                                                                      \
        PyObject *const refs_[] = {__VA_ARGS__};                              \
        release_all(refs_, sizeof refs_ / sizeof refs_[0]);                   \
    } while (0)

enum { REAL, INTEGER, BOOLEAN };
static const char *const set_methods[] = {"set_real", "set_integer", "set_boolean"};
static const char *const get_methods[] = {"get_real", "get_integer", "get_boolean"};
static const char *const set_functions[] = {"fmi2SetReal", "fmi2SetInteger", "fmi2SetBoolean"};
static const char *const get_functions[] = {"fmi2GetReal", "fmi2GetInteger", "fmi2GetBoolean"};

static void release_fast_path(Wrapper *w)
{
    RELEASE(w->set[0], w->set[1], w->set[2], w->get[0], w->get[1], w->get[2],
            w->do_step, w->log_queue, w->slave);
    memset(w->set, 0, sizeof w->set);
    memset(w->get, 0, sizeof w->get);
    w->slave = w->do_step = w->log_queue = NULL;
}

/* The slave fmucore.Slave filed for this thread, if it is the one just instantiated. */
static void take_fast_path(Wrapper *w, const char *instance_name)
{
    pthread_once(&py_once, find_python);
    if (!py_found || !py.IsInitialized())
        return;
    int gil = enter_python();
    PyObject *registry = py.Import_ImportModule("_fmurig_slaves");
    PyObject *by_thread = registry ? py.Object_GetAttrString(registry, "by_thread") : NULL;
    PyObject *key = py.Long_FromUnsignedLong(py.Thread_get_thread_ident());
    PyObject *slave = by_thread && key ? py.Dict_GetItem(by_thread, key) : NULL;
    PyObject *name = slave ? py.Object_GetAttrString(slave, "instance_name") : NULL;
    const char *text = name ? py.Unicode_AsUTF8(name) : NULL;
    if (text && !strcmp(text, instance_name)) {
        py.IncRef(slave);
        w->slave = slave;
        int complete = 1;
        for (int k = REAL; k <= BOOLEAN; k++) {
            w->set[k] = py.Object_GetAttrString(slave, set_methods[k]);
            w->get[k] = py.Object_GetAttrString(slave, get_methods[k]);
            complete = complete && w->set[k] && w->get[k];
        }
        w->do_step = py.Object_GetAttrString(slave, "do_step");
        /* pythonfmu appends to this list and empties it in place, never replaces it */
        w->log_queue = py.Object_GetAttrString(slave, "log_queue");
        if (!complete || !w->do_step || !w->log_queue)
            release_fast_path(w);
        py.Dict_DelItem(by_thread, key);
    }
    RELEASE(name, key, by_thread, registry);
    py.Err_Clear();
    leave_python(gil);
}

/* After a fast call (GIL held): report a raised exception as an error, deliver the
   messages the slave queued. */
static fmi2Status finish_fast_call(Wrapper *w, const char *function, fmi2Status status)
{
    if (py.Err_Occurred()) {
        PyObject *type, *value, *trace;
        py.Err_Fetch(&type, &value, &trace);
        PyObject *text = value ? py.Object_Str(value) : NULL;
        const char *message = text ? py.Unicode_AsUTF8(text) : NULL;
        char line[4096];
        snprintf(line, sizeof line, "%s: %s", function, message ? message : "Python exception");
        if (w->host.logger)
            w->host.logger(w->host.componentEnvironment, w->name, fmi2Error, "logStatusError", line);
        RELEASE(text, type, value, trace);
        py.Err_Clear();
        status = fmi2Error;
    }
    if (py.List_Size(w->log_queue) > 0) {
        fmi2Status delivery = api.SetReal(w->inner, NULL, 0, NULL);
        if (delivery > status)
            status = delivery;
    }
    return status;
}

static PyObject *references(const fmi2ValueReference vr[], size_t n)
{
    PyObject *list = py.List_New((long)n);
    for (size_t i = 0; list && i < n; i++)
        py.List_SetItem(list, (long)i, py.Long_FromUnsignedLong(vr[i]));
    return list;
}

/* slave.set_*(vrs, values) with `values` fmi2Real, fmi2Integer or fmi2Boolean */
static fmi2Status fast_set(Wrapper *w, int kind, const fmi2ValueReference vr[], size_t n, const void *v)
{
    int gil = enter_python();
    PyObject *vrs = references(vr, n), *values = py.List_New((long)n);
    for (size_t i = 0; values && i < n; i++) {
        PyObject *item = kind == REAL ? py.Float_FromDouble(((const fmi2Real *)v)[i])
                       : kind == INTEGER ? py.Long_FromLong(((const fmi2Integer *)v)[i])
                       : py.Bool_FromLong(((const fmi2Boolean *)v)[i]);
        py.List_SetItem(values, (long)i, item);
    }
    PyObject *result = vrs && values ? py.Object_CallFunctionObjArgs(w->set[kind], vrs, values, NULL) : NULL;
    RELEASE(result, values, vrs);
    fmi2Status status = finish_fast_call(w, set_functions[kind], fmi2OK);
    leave_python(gil);
    return status;
}

/* values = slave.get_*(vrs), into fmi2Real, fmi2Integer or fmi2Boolean `v` */
static fmi2Status fast_get(Wrapper *w, int kind, const fmi2ValueReference vr[], size_t n, void *v)
{
    int gil = enter_python();
    PyObject *vrs = references(vr, n);
    PyObject *result = vrs ? py.Object_CallFunctionObjArgs(w->get[kind], vrs, NULL) : NULL;
    fmi2Status status = fmi2OK;
    if (result) {
        if (py.List_Size(result) != (long)n) {
            py.Err_Clear();
            if (w->host.logger) {
                char line[256];
                snprintf(line, sizeof line, "%s: %s returned a wrong number of values",
                         get_functions[kind], get_methods[kind]);
                w->host.logger(w->host.componentEnvironment, w->name, fmi2Error, "logStatusError", line);
            }
            status = fmi2Error;
        }
        for (size_t i = 0; status == fmi2OK && i < n; i++) {
            PyObject *item = py.List_GetItem(result, (long)i);
            if (kind == REAL)
                ((fmi2Real *)v)[i] = py.Float_AsDouble(item);
            else if (kind == INTEGER)
                ((fmi2Integer *)v)[i] = (fmi2Integer)py.Long_AsLong(item);
            else
                ((fmi2Boolean *)v)[i] = py.Object_IsTrue(item) > 0 ? fmi2True : fmi2False;
            if (py.Err_Occurred())
                break;
        }
    }
    RELEASE(result, vrs);
    status = finish_fast_call(w, get_functions[kind], status);
    leave_python(gil);
    return status;
}

static fmi2Status fast_do_step(Wrapper *w, fmi2Real t, fmi2Real h)
{
    int gil = enter_python();
    PyObject *time = py.Float_FromDouble(t), *step = py.Float_FromDouble(h);
    PyObject *result = time && step ? py.Object_CallFunctionObjArgs(w->do_step, time, step, NULL) : NULL;
    fmi2Status status = fmi2OK;
    if (result) {
        int done = py.Object_IsTrue(result);
        status = done > 0 ? fmi2OK : fmi2Discard;  /* pythonfmu: a refused step discards */
    }
    RELEASE(result, step, time);
    status = finish_fast_call(w, "fmi2DoStep", status);
    leave_python(gil);
    return status;
}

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
    pthread_once(&python_once, start_python);
    if (!python_ready)
        return refuse(functions, instanceName, "fmi2Instantiate: no usable Python found. This FMU "
                      "needs a CPython 3.10 or newer with its shared library (libpython3.x.so); "
                      "tried: %s. Set FMURIG_PYTHON to a python executable or a libpython3.x.so "
                      "file.", python_tried);
    if (loggingOn == fmi2True && functions->logger)
        functions->logger(functions->componentEnvironment, instanceName ? instanceName : "", fmi2OK,
                          "logAll", "fmi2Instantiate: %s", python_started);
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
    w->error_logged = w->warning_logged = 0;
    return transition(w, api.EnterInitializationMode(w->inner), INITIALIZATION_MODE);
}

fmi2Status fmi2ExitInitializationMode(fmi2Component c)
{
    Wrapper *w = (Wrapper *)c;
    if (!allowed(w, "fmi2ExitInitializationMode", MASK_fmi2ExitInitializationMode))
        return fmi2Error;
    w->error_logged = w->warning_logged = 0;
    return transition(w, api.ExitInitializationMode(w->inner), STEP_COMPLETE);
}

fmi2Status fmi2Terminate(fmi2Component c)
{
    Wrapper *w = (Wrapper *)c;
    if (!allowed(w, "fmi2Terminate", MASK_fmi2Terminate))
        return fmi2Error;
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
{ GUARDED("fmi2GetString", MASK_fmi2GetValues, api.GetString(w->inner, vr, n, v)) }
fmi2Status fmi2SetReal(fmi2Component c, const fmi2ValueReference vr[], size_t n, const fmi2Real v[])
{ GUARDED("fmi2SetReal", MASK_fmi2SetValues, w->slave ? fast_set(w, REAL, vr, n, v) : api.SetReal(w->inner, vr, n, v)) }
fmi2Status fmi2SetInteger(fmi2Component c, const fmi2ValueReference vr[], size_t n, const fmi2Integer v[])
{ GUARDED("fmi2SetInteger", MASK_fmi2SetValues, w->slave ? fast_set(w, INTEGER, vr, n, v) : api.SetInteger(w->inner, vr, n, v)) }
fmi2Status fmi2SetBoolean(fmi2Component c, const fmi2ValueReference vr[], size_t n, const fmi2Boolean v[])
{ GUARDED("fmi2SetBoolean", MASK_fmi2SetValues, w->slave ? fast_set(w, BOOLEAN, vr, n, v) : api.SetBoolean(w->inner, vr, n, v)) }
fmi2Status fmi2SetString(fmi2Component c, const fmi2ValueReference vr[], size_t n, const fmi2String v[])
{ GUARDED("fmi2SetString", MASK_fmi2SetValues, api.SetString(w->inner, vr, n, v)) }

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
            api.GetDirectionalDerivative(w->inner, u, nu, z, nz, dv, dz))
}
fmi2Status fmi2SetRealInputDerivatives(fmi2Component c, const fmi2ValueReference vr[], size_t n,
                                       const fmi2Integer order[], const fmi2Real v[])
{ if (n && !order) v = NULL;
  GUARDED("fmi2SetRealInputDerivatives", MASK_fmi2SetRealInputDerivatives,
          api.SetRealInputDerivatives(w->inner, vr, n, order, v)) }
fmi2Status fmi2GetRealOutputDerivatives(fmi2Component c, const fmi2ValueReference vr[], size_t n,
                                        const fmi2Integer order[], fmi2Real v[])
{ if (n && !order) v = NULL;
  GUARDED("fmi2GetRealOutputDerivatives", MASK_fmi2GetRealOutputDerivatives,
          api.GetRealOutputDerivatives(w->inner, vr, n, order, v)) }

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
