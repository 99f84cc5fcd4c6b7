/*
 * Part of the FMUs' status shim (fmi_status_shim.c includes
 * it once, after its Wrapper and the inner library's functions).
 *
 * Fast path. pythonfmu's C++ layer costs about 1 µs per call (method looked up by
 * name, a second Python call to collect log messages, ...), as much as a small
 * model's step. fmi2Set/Get of Real, Integer and Boolean and fmi2DoStep therefore
 * call the slave's Python methods directly: fmucore.Slave files each new slave under its thread in
 * the module `_fmurig_slaves` (pythonfmu constructs it on the instantiating thread),
 * the shim takes it from there after instantiation, and messages the slave queued
 * are delivered by pythonfmu's own code (a zero-length fmi2SetReal). The Python C
 * API is looked up in the process at run time; without it, every call is forwarded.
 */
#ifndef FMURIG_FAST_PATH_H
#define FMURIG_FAST_PATH_H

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
    PyObject *(*Tuple_GetItem)(PyObject *, long);
    long (*Tuple_Size)(PyObject *);
    int (*Dict_SetItem)(PyObject *, PyObject *, PyObject *);
    PyObject *(*Unicode_InternFromString)(const char *);
    PyObject *None;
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
    PY(Tuple_GetItem, "PyTuple_GetItem") PY(Tuple_Size, "PyTuple_Size")
    PY(Dict_SetItem, "PyDict_SetItem") PY(Unicode_InternFromString, "PyUnicode_InternFromString")
    PY(None, "_Py_NoneStruct")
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

struct FastIO;
static void free_fast_io(struct FastIO *io);
static struct FastIO *take_fast_io(PyObject *slave);

static void release_fast_path(Wrapper *w)
{
    free_fast_io(w->io);
    w->io = NULL;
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
        w->io = take_fast_io(slave);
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

#include "fast_io.h"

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
    fmi2Status status;
    if (w->io && io_set(w, kind, vr, n, v, &status))
        return status;
    forget_values(w);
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
    status = finish_fast_call(w, set_functions[kind], fmi2OK);
    leave_python(gil);
    return status;
}

/* values = slave.get_*(vrs), into fmi2Real, fmi2Integer or fmi2Boolean `v` */
static fmi2Status fast_get(Wrapper *w, int kind, const fmi2ValueReference vr[], size_t n, void *v)
{
    fmi2Status status = fmi2OK;
    if (w->io && io_get(w, kind, vr, n, v, &status))
        return status;
    flush_inputs(w);
    int gil = enter_python();
    PyObject *vrs = references(vr, n);
    PyObject *result = vrs ? py.Object_CallFunctionObjArgs(w->get[kind], vrs, NULL) : NULL;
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
    if (w->io)
        return io_do_step(w, t, h);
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

#endif
