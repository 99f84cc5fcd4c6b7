/*
 * Part of the FMUs' status shim (fast_path.h includes it once, after finish_fast_call).
 *
 * Inputs written and outputs kept in C. A host's step of a small component is three
 * FMI calls (set the inputs, doStep, get the outputs), and each call into Python costs
 * about as much as the model's own work. So, for the variables fmucore.Slave declares
 * (its `fast_io`):
 *   - fmi2Set* of inputs does not enter Python: C notes the values, and writes those
 *     that changed into the slave's attributes at the next call into Python (a get,
 *     the step, or any other: `flush_inputs`), in the same entry;
 *   - fmi2DoStep is one call, `step_and_read`, which also returns the outputs that
 *     depend on no input; a get of outputs whose values are not kept calls
 *     `outputs_now`, which returns every output;
 *   - the values are kept until the slave could have changed: any other call into
 *     Python forgets them (a slow set or get, a step, reset, an FMU state restored,
 *     the mode changes), an input written forgets them too. A get served from them
 *     returns exactly what the slave's getters returned, with the slave unchanged since.
 * Anything else (parameters, other references, strings) takes fast_path.h's calls.
 */
#ifndef FMURIG_FAST_IO_H
#define FMURIG_FAST_IO_H

#define MAX_FAST_REFERENCE 100000

typedef struct {
    unsigned vr;
    int kind;
    PyObject *name;      /* the slave's attribute */
    double value;        /* the value written, when `known` */
    int known;
    int pending;         /* `value` is not in the slave's attributes yet */
} FastInput;

typedef struct {
    unsigned vr;
    int kind;
    int of_state;        /* depends on no input: `step_and_read` returns it */
} FastOutput;

struct FastIO {
    PyObject *attributes, *step_and_read, *outputs_now, *from_inputs, *none;
    FastInput *inputs;
    FastOutput *outputs;
    double *values;      /* of the outputs, valid for those `kept` says */
    int n_inputs, n_outputs, n_state;
    int *input_at, *output_at;   /* value reference -> index, or -1 */
    unsigned n_references;
    int kept;            /* 0 nothing, 1 the outputs of the state, 2 every output */
    int stepped;         /* a step since an input was last written */
    int pending;         /* inputs to write, and `_from_inputs` to reset, at the next entry */
};

static void free_fast_io(struct FastIO *io)
{
    if (!io)
        return;
    for (int i = 0; io->inputs && i < io->n_inputs; i++)
        RELEASE(io->inputs[i].name);
    RELEASE(io->attributes, io->step_and_read, io->outputs_now, io->from_inputs);
    free(io->inputs);
    free(io->outputs);
    free(io->values);
    free(io->input_at);
    free(io->output_at);
    free(io);
}

/* The inputs set since the last call into Python into the slave's attributes, and
   `_from_inputs` reset: what a model computed from its inputs is stale now
   (fmucore.Slave._set_inputs). GIL held; 0 (a Python error set) if that failed. */
static int write_pending(Wrapper *w)
{
    struct FastIO *io = w->io;
    if (!io || !io->pending)
        return 1;
    io->pending = 0;
    int ok = 1;
    for (int i = 0; ok && i < io->n_inputs; i++) {
        FastInput *input = &io->inputs[i];
        if (!input->pending)
            continue;
        input->pending = 0;
        PyObject *item = input->kind == REAL ? py.Float_FromDouble(input->value)
                       : input->kind == INTEGER ? py.Long_FromLong((long)input->value)
                       : py.Bool_FromLong(input->value != 0.0);
        ok = item && py.Dict_SetItem(io->attributes, input->name, item) == 0;
        RELEASE(item);
    }
    ok = ok && py.Dict_SetItem(io->attributes, io->from_inputs, io->none) == 0;
    if (!ok) {
        io->kept = 0;
        for (int i = 0; i < io->n_inputs; i++)
            io->inputs[i].known = io->inputs[i].pending = 0;
    }
    return ok;
}

/* Before any call into the slave but the fast ones (which write the inputs themselves):
   the inputs set so far written into it, a failure logged. */
static void flush_inputs(Wrapper *w)
{
    if (!w->io || !w->io->pending)
        return;
    int gil = enter_python();
    finish_fast_call(w, "fmi2SetReal", write_pending(w) ? fmi2OK : fmi2Error);
    leave_python(gil);
}

/* Forget what C knows of the slave (the inputs set so far written first): the next set
   writes every value, the next get asks. */
static void forget_values(Wrapper *w)
{
    struct FastIO *io = w->io;
    if (!io)
        return;
    flush_inputs(w);
    io->kept = 0;
    io->stepped = 1;
    for (int i = 0; i < io->n_inputs; i++)
        io->inputs[i].known = 0;
}

static int item_int(PyObject *tuple, long i, long *into)
{
    PyObject *item = py.Tuple_GetItem(tuple, i);
    *into = item ? py.Long_AsLong(item) : -1;
    return item && !py.Err_Occurred();
}

/* The tables of slave.fast_io() (GIL held); NULL if the slave has none. */
static struct FastIO *take_fast_io(PyObject *slave)
{
    struct FastIO *io = calloc(1, sizeof *io);
    PyObject *method = io ? py.Object_GetAttrString(slave, "fast_io") : NULL;
    PyObject *tables = method ? py.Object_CallFunctionObjArgs(method, NULL) : NULL;
    PyObject *inputs = tables ? py.Tuple_GetItem(tables, 0) : NULL;
    PyObject *outputs = tables ? py.Tuple_GetItem(tables, 1) : NULL;
    int ok = inputs && outputs;
    if (ok) {
        io->attributes = py.Object_GetAttrString(slave, "__dict__");
        io->step_and_read = py.Object_GetAttrString(slave, "step_and_read");
        io->outputs_now = py.Object_GetAttrString(slave, "outputs_now");
        io->from_inputs = py.Unicode_InternFromString("_from_inputs");
        io->none = py.None;
        io->n_inputs = (int)py.Tuple_Size(inputs);
        io->n_outputs = (int)py.Tuple_Size(outputs);
        io->inputs = calloc((size_t)io->n_inputs + 1, sizeof *io->inputs);
        io->outputs = calloc((size_t)io->n_outputs + 1, sizeof *io->outputs);
        io->values = calloc((size_t)io->n_outputs + 1, sizeof *io->values);
        ok = io->attributes && io->step_and_read && io->outputs_now && io->from_inputs && io->inputs
             && io->outputs && io->values;
    }
    long vr, kind, of_state, largest = -1;
    for (int i = 0; ok && i < io->n_inputs; i++) {
        PyObject *entry = py.Tuple_GetItem(inputs, i);
        PyObject *name = entry ? py.Tuple_GetItem(entry, 2) : NULL;
        ok = name && item_int(entry, 0, &vr) && item_int(entry, 1, &kind) && vr >= 0 && vr < MAX_FAST_REFERENCE;
        if (ok) {
            py.IncRef(name);
            io->inputs[i] = (FastInput){(unsigned)vr, (int)kind, name, 0.0, 0};
            largest = vr > largest ? vr : largest;
        }
    }
    for (int i = 0; ok && i < io->n_outputs; i++) {
        PyObject *entry = py.Tuple_GetItem(outputs, i);
        ok = entry && item_int(entry, 0, &vr) && item_int(entry, 1, &kind) && item_int(entry, 2, &of_state)
             && vr >= 0 && vr < MAX_FAST_REFERENCE;
        if (ok) {
            io->outputs[i] = (FastOutput){(unsigned)vr, (int)kind, of_state != 0};
            io->n_state += of_state != 0;
            largest = vr > largest ? vr : largest;
        }
    }
    if (ok) {
        io->n_references = (unsigned)(largest + 1);
        io->input_at = malloc(((size_t)io->n_references + 1) * sizeof *io->input_at);
        io->output_at = malloc(((size_t)io->n_references + 1) * sizeof *io->output_at);
        ok = io->input_at && io->output_at;
    }
    for (unsigned r = 0; ok && r < io->n_references; r++)
        io->input_at[r] = io->output_at[r] = -1;
    for (int i = 0; ok && i < io->n_inputs; i++)
        io->input_at[io->inputs[i].vr] = i;
    for (int i = 0; ok && i < io->n_outputs; i++)
        io->output_at[io->outputs[i].vr] = i;
    RELEASE(tables, method);
    py.Err_Clear();
    if (!ok) {
        free_fast_io(io);
        return NULL;
    }
    io->stepped = 1;
    return io;
}

static double value_of(int kind, const void *v, size_t i)
{
    return kind == REAL ? ((const fmi2Real *)v)[i]
         : kind == INTEGER ? (double)((const fmi2Integer *)v)[i] : (double)((const fmi2Boolean *)v)[i];
}

static int same_value(double a, double b)
{
    return memcmp(&a, &b, sizeof a) == 0;   /* bit for bit: -0.0 and NaN payloads count */
}

/* fmi2Set* of inputs only: the values noted, written into the slave at its next call
   (`write_pending`); 0 if a reference is not an input of this type, nothing then done. */
static int io_set(Wrapper *w, int kind, const fmi2ValueReference vr[], size_t n, const void *v,
                  fmi2Status *status)
{
    struct FastIO *io = w->io;
    for (size_t i = 0; i < n; i++) {
        int k = vr[i] < io->n_references ? io->input_at[vr[i]] : -1;
        if (k < 0 || io->inputs[k].kind != kind)
            return 0;
    }
    /* after a step, a set (even of the same values) means "the inputs of this instant"
       (fmurig/fmu/sampling.py): `_from_inputs` is reset then too */
    int changed = io->stepped;
    for (size_t i = 0; i < n; i++) {
        FastInput *input = &io->inputs[io->input_at[vr[i]]];
        double value = value_of(kind, v, i);
        if (input->known && same_value(input->value, value))
            continue;
        input->value = value;
        input->known = input->pending = 1;
        changed = 1;
    }
    if (changed) {
        io->pending = 1;
        io->kept = io->stepped = 0;
    }
    *status = fmi2OK;
    return 1;
}

/* The values of `list` (Python numbers) into the kept outputs, those of the state
   (`of_state`) or every one; 0 if it is not such a list. */
static int keep(struct FastIO *io, PyObject *list, int of_state)
{
    long expected = of_state ? io->n_state : io->n_outputs;
    if (!list || py.List_Size(list) != expected) {
        py.Err_Clear();
        return 0;
    }
    long j = 0;
    for (int i = 0; i < io->n_outputs; i++) {
        if (of_state && !io->outputs[i].of_state)
            continue;
        io->values[i] = py.Float_AsDouble(py.List_GetItem(list, j++));
        if (py.Err_Occurred()) {
            py.Err_Clear();
            return 0;
        }
    }
    return 1;
}

/* fmi2Get* of outputs only, from the kept values (every output asked of the slave if one
   asked is not kept); 0 if a reference is not an output of this type. */
static int io_get(Wrapper *w, int kind, const fmi2ValueReference vr[], size_t n, void *v, fmi2Status *status)
{
    struct FastIO *io = w->io;
    int complete = 1;
    for (size_t i = 0; i < n; i++) {
        int k = vr[i] < io->n_references ? io->output_at[vr[i]] : -1;
        if (k < 0 || io->outputs[k].kind != kind)
            return 0;
        complete = complete && (io->kept == 2 || (io->kept == 1 && io->outputs[k].of_state));
    }
    *status = fmi2OK;
    if (!complete) {
        int gil = enter_python();
        PyObject *list = write_pending(w) ? py.Object_CallFunctionObjArgs(io->outputs_now, NULL) : NULL;
        io->kept = !py.Err_Occurred() && keep(io, list, 0) ? 2 : 0;
        RELEASE(list);
        *status = finish_fast_call(w, get_functions[kind], fmi2OK);
        if (*status > fmi2Warning)
            io->kept = 0;
        else if (!io->kept) {
            if (w->host.logger)
                w->host.logger(w->host.componentEnvironment, w->name, fmi2Error, "logStatusError",
                               "%s: the slave's outputs_now did not return a value per output",
                               get_functions[kind]);
            *status = fmi2Error;
        }
        leave_python(gil);
        if (*status > fmi2Warning)
            return 1;
    }
    for (size_t i = 0; i < n; i++) {
        double value = io->values[io->output_at[vr[i]]];
        if (kind == REAL)
            ((fmi2Real *)v)[i] = value;
        else if (kind == INTEGER)
            ((fmi2Integer *)v)[i] = (fmi2Integer)value;
        else
            ((fmi2Boolean *)v)[i] = value != 0.0 ? fmi2True : fmi2False;
    }
    return 1;
}

/* fmi2DoStep as one call: step_and_read, its outputs kept. */
static fmi2Status io_do_step(Wrapper *w, fmi2Real t, fmi2Real h)
{
    struct FastIO *io = w->io;
    int gil = enter_python();
    PyObject *time = py.Float_FromDouble(t), *step = py.Float_FromDouble(h);
    PyObject *list = time && step && write_pending(w)
                   ? py.Object_CallFunctionObjArgs(io->step_and_read, time, step, NULL) : NULL;
    fmi2Status status = fmi2OK;
    io->kept = 0;
    io->stepped = 1;
    if (list && list == io->none)
        status = fmi2Discard;     /* pythonfmu: a refused step discards */
    else if (list && keep(io, list, 1))
        io->kept = 1;
    RELEASE(list, step, time);
    status = finish_fast_call(w, "fmi2DoStep", status);
    leave_python(gil);
    return status;
}

#endif
