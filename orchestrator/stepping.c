/*
 * The stepping loop of the co-simulation master (docs/master_timing.md), in C.
 *
 * orchestrator/master.py plans a run in Python (instantiation, initialization,
 * messages) and hands the tick loop to this library: per tick it moves values
 * along the connections, calls fmi2Set*, fmi2DoStep and fmi2Get* through the
 * FMUs' own function pointers and appends the recorded rows, so the master
 * costs no Python per call. Semantics, as master.py documents them:
 *
 *   tick k, t = start + k*h:
 *     1. outputs read after a step that ended at k become visible;
 *     2. feedthrough pass: due components in pass order set inputs, read outputs;
 *     3. every due component records its row at t;
 *     4. (not at the last tick) due components outside the pass set inputs, every
 *        due component steps over [t, t + m*h], those outside the pass read
 *        outputs, visible at k + m.
 *
 * Values are kept as doubles (Integer and Boolean exactly). A failing call or a
 * non-finite Real output stops the loop with the culprit in `Failure`. The loop also
 * returns between two ticks when `stepping_stop_requested` is set (by the master's
 * signal handler, which may run inside an FMU's Python call) or when a time slice of
 * wall time has passed, so that the master answers a signal promptly and stops at one
 * consistent tick. The wall
 * time of each component's calls is summed (two clock reads per call group).
 */
#include <math.h>
#include <time.h>
#include <stdlib.h>
#include <string.h>

enum { REAL = 0, INTEGER = 1, BOOLEAN = 2 };
enum { OK = 0, FAILED_GET = 1, FAILED_SET = 2, FAILED_STEP = 3, NON_FINITE = 4, FAILED_RECORD = 5 };
#define MAX_GROUPS 3
#define TIME_SLICE 0.1   /* s of wall time per loop_run call at most */

volatile int stepping_stop_requested;

typedef int (*GetFunction)(void *, const unsigned *, size_t, void *);
typedef int (*SetFunction)(void *, const unsigned *, size_t, const void *);
typedef int (*DoStepFunction)(void *, double, double, int);

typedef struct {
    int type;
    void *function;
    size_t n;
    unsigned *vrs;
    int *places;      /* outputs: output position; inputs: value index; extras: column */
    double *reals;    /* call buffer for Real */
    int *ints;        /* call buffer for Integer and Boolean */
} Group;

typedef struct {
    void *component;
    DoStepFunction do_step;
    long m;
    int in_pass;
    int n_outputs, offset;
    Group outputs[MAX_GROUPS], inputs[MAX_GROUPS], extras[MAX_GROUPS];
    int n_outputs_groups, n_inputs_groups, n_extras_groups;
    double *pending;
    long pending_tick;
    int n_columns;    /* recorded columns after time */
    int *columns;     /* output position, or -1 for a variable read when recording */
    double *rows;
    int n_rows, capacity;
    double seconds;   /* wall time in this component's FMI calls during loop_run */
} Slot;

typedef struct {
    int slot, kind, group, status, position;
    long tick;
    double value;
} Failure;

typedef struct {
    int n_slots;
    Slot *slots;
    double *values;   /* every component's visible outputs */
    int n_values;
    int n_passes;
    int *passes;
    long total, k;
    long settled;     /* the tick whose steps 1–2 loop_settle has done, or -1 */
    long recorded;    /* the last tick whose rows every component has recorded, or -1 */
    int warned;       /* a call answered fmi2Warning since loop_warned last cleared it */
    double start, h;
    Failure failure;
} Loop;

Loop *loop_new(int n_slots, int n_values, long total, double start, double h)
{
    Loop *loop = calloc(1, sizeof(Loop));
    loop->n_slots = n_slots;
    loop->slots = calloc(n_slots, sizeof(Slot));
    loop->values = calloc(n_values > 0 ? n_values : 1, sizeof(double));
    loop->n_values = n_values;
    loop->total = total;
    loop->settled = -1;
    loop->recorded = -1;
    loop->start = start;
    loop->h = h;
    return loop;
}

void loop_slot(Loop *loop, int index, void *component, void *do_step, long m, int n_outputs,
               int offset, int n_columns, const int *columns, int capacity)
{
    Slot *s = &loop->slots[index];
    s->component = component;
    s->do_step = (DoStepFunction)do_step;
    s->m = m;
    s->n_outputs = n_outputs;
    s->offset = offset;
    s->pending = calloc(n_outputs > 0 ? n_outputs : 1, sizeof(double));
    s->pending_tick = -1;
    s->n_columns = n_columns;
    s->columns = malloc((n_columns > 0 ? n_columns : 1) * sizeof(int));
    memcpy(s->columns, columns, n_columns * sizeof(int));
    s->capacity = capacity;
    s->rows = malloc((size_t)capacity * (n_columns + 1) * sizeof(double));
}

/* which: 0 outputs, 1 inputs, 2 variables read when recording; returns the group's index */
int loop_group(Loop *loop, int index, int which, int type, void *function, int n,
               const unsigned *vrs, const int *places)
{
    Slot *s = &loop->slots[index];
    Group *groups = which == 0 ? s->outputs : which == 1 ? s->inputs : s->extras;
    int *count = which == 0 ? &s->n_outputs_groups : which == 1 ? &s->n_inputs_groups : &s->n_extras_groups;
    if (*count == MAX_GROUPS)
        return -1;
    Group *g = &groups[*count];
    g->type = type;
    g->function = function;
    g->n = n;
    g->vrs = malloc(n * sizeof(unsigned));
    memcpy(g->vrs, vrs, n * sizeof(unsigned));
    g->places = malloc(n * sizeof(int));
    memcpy(g->places, places, n * sizeof(int));
    g->reals = calloc(n, sizeof(double));
    g->ints = calloc(n, sizeof(int));
    return (*count)++;
}

void loop_passes(Loop *loop, int n, const int *order)
{
    loop->n_passes = n;
    loop->passes = malloc((n > 0 ? n : 1) * sizeof(int));
    memcpy(loop->passes, order, n * sizeof(int));
    for (int i = 0; i < n; i++)
        loop->slots[order[i]].in_pass = 1;
}

static double now(void)
{
    struct timespec ts;
    clock_gettime(CLOCK_MONOTONIC, &ts);
    return ts.tv_sec + 1e-9 * ts.tv_nsec;
}

/* Whether a call's status stops the loop (above fmi2Warning); a warning is remembered. */
static int failing(Loop *loop, int status)
{
    if (status == 1)
        loop->warned = 1;
    return status > 1;
}

static int fail(Loop *loop, int slot, int kind, int group, int status)
{
    loop->failure = (Failure){slot, kind, group, status, -1, loop->k, 0.0};
    return -1;
}

/* fmi2Get* of a group into `into` (indexed by g->places); Real values must be finite */
static int get_group(Loop *loop, int index, int kind, int gi, Group *g, double *into)
{
    Slot *s = &loop->slots[index];
    void *buffer = g->type == REAL ? (void *)g->reals : (void *)g->ints;
    int status = ((GetFunction)g->function)(s->component, g->vrs, g->n, buffer);
    if (failing(loop, status))
        return fail(loop, index, kind, gi, status);
    if (g->type == REAL) {
        for (size_t i = 0; i < g->n; i++) {
            double v = g->reals[i];
            if (!isfinite(v)) {
                fail(loop, index, NON_FINITE, gi, 0);
                loop->failure.position = g->places[i];
                loop->failure.value = v;
                return -1;
            }
            into[g->places[i]] = v;
        }
    } else {
        for (size_t i = 0; i < g->n; i++)
            into[g->places[i]] = (double)g->ints[i];
    }
    return 0;
}

static int read_outputs(Loop *loop, int index, double *into)
{
    Slot *s = &loop->slots[index];
    for (int gi = 0; gi < s->n_outputs_groups; gi++)
        if (get_group(loop, index, FAILED_GET, gi, &s->outputs[gi], into))
            return -1;
    return 0;
}

static int write_inputs(Loop *loop, int index)
{
    Slot *s = &loop->slots[index];
    for (int gi = 0; gi < s->n_inputs_groups; gi++) {
        Group *g = &s->inputs[gi];
        const void *buffer;
        if (g->type == REAL) {
            for (size_t i = 0; i < g->n; i++)
                g->reals[i] = loop->values[g->places[i]];
            buffer = g->reals;
        } else {
            for (size_t i = 0; i < g->n; i++) {
                double v = loop->values[g->places[i]];
                g->ints[i] = g->type == BOOLEAN ? v != 0.0 : (int)v;
            }
            buffer = g->ints;
        }
        int status = ((SetFunction)g->function)(s->component, g->vrs, g->n, buffer);
        if (failing(loop, status))
            return fail(loop, index, FAILED_SET, gi, status);
    }
    return 0;
}

static int record(Loop *loop, int index, double t)
{
    Slot *s = &loop->slots[index];
    double *row = s->rows + (size_t)s->n_rows * (s->n_columns + 1);
    const double *visible = loop->values + s->offset;
    row[0] = t;
    for (int c = 0; c < s->n_columns; c++)
        if (s->columns[c] >= 0)
            row[c + 1] = visible[s->columns[c]];
    for (int gi = 0; gi < s->n_extras_groups; gi++) {
        Group *g = &s->extras[gi];
        void *buffer = g->type == REAL ? (void *)g->reals : (void *)g->ints;
        int status = ((GetFunction)g->function)(s->component, g->vrs, g->n, buffer);
        if (failing(loop, status))
            return fail(loop, index, FAILED_RECORD, gi, status);
        for (size_t i = 0; i < g->n; i++)
            row[g->places[i] + 1] = g->type == REAL ? g->reals[i] : (double)g->ints[i];
    }
    /* release: a thread reading n_rows (loop_recorded_rows) sees the row complete */
    __atomic_store_n(&s->n_rows, s->n_rows + 1, __ATOMIC_RELEASE);
    return 0;
}

/* Initialization helpers: set a component's inputs / read its outputs (visible now). */
int loop_write_inputs(Loop *loop, int index)
{
    return write_inputs(loop, index);
}

int loop_read_outputs(Loop *loop, int index)
{
    return read_outputs(loop, index, loop->values + loop->slots[index].offset);
}

/* Steps 1–2 of tick k: the outputs due at k become visible, then the feedthrough pass. */
static int begin_tick(Loop *loop, long k)
{
    for (int i = 0; i < loop->n_slots; i++) {
        Slot *s = &loop->slots[i];
        if (s->pending_tick == k) {
            memcpy(loop->values + s->offset, s->pending, s->n_outputs * sizeof(double));
            s->pending_tick = -1;
        }
    }
    for (int p = 0; p < loop->n_passes; p++) {
        int i = loop->passes[p];
        Slot *s = &loop->slots[i];
        if (k % s->m == 0) {
            double started = now();
            if (write_inputs(loop, i) || loop_read_outputs(loop, i))
                return -1;
            s->seconds += now() - started;
        }
    }
    return 0;
}

/* The values visible at the next tick (steps 1–2 of it, nothing stepped): what a system
   exported as one FMU reports at the end of its communication step. loop_run then starts
   that tick at step 3, so every FMU sees the calls `fmurig run` makes; calling it again
   at the same tick repeats the feedthrough pass (an exposed input was set since). */
int loop_settle(Loop *loop)
{
    int failed = begin_tick(loop, loop->k);
    loop->settled = failed ? -1 : loop->k;
    return failed;
}

double *loop_values(Loop *loop)
{
    return loop->values;
}

/* Run ticks k .. until (≤ total); returns 0 when done, 1 when it returned earlier
   between two ticks (stop requested, or the time slice used), -1 on a failure. Each
   component records at most one row per tick: the caller empties the rows
   (loop_rows, loop_clear_rows) before they exceed capacity. */
int loop_run(Loop *loop, long until)
{
    const long total = loop->total;
    const double deadline = now() + TIME_SLICE;
    for (; loop->k <= until; loop->k++) {
        const long k = loop->k;
        if (stepping_stop_requested || now() > deadline)
            return 1;
        const double t = loop->start + (double)k * loop->h;
        if (k != loop->settled && begin_tick(loop, k))
            return -1;
        for (int i = 0; i < loop->n_slots; i++)
            if (k % loop->slots[i].m == 0 && record(loop, i, t))
                return -1;
        __atomic_store_n(&loop->recorded, k, __ATOMIC_RELEASE);
        if (k == total)
            continue;
        for (int i = 0; i < loop->n_slots; i++) {
            Slot *s = &loop->slots[i];
            if (k % s->m != 0 || k + s->m > total)
                continue;
            double started = now();
            if (!s->in_pass && write_inputs(loop, i))
                return -1;
            int status = s->do_step(s->component, t, (double)s->m * loop->h, 1);
            if (failing(loop, status))
                return fail(loop, i, FAILED_STEP, 0, status);
            s->seconds += now() - started;
        }
        for (int i = 0; i < loop->n_slots; i++) {
            Slot *s = &loop->slots[i];
            if (k % s->m == 0 && !s->in_pass && k + s->m <= total) {
                double started = now();
                if (read_outputs(loop, i, s->pending))
                    return -1;
                s->pending_tick = k + s->m;
                s->seconds += now() - started;
            }
        }
    }
    return 0;
}

double loop_seconds(const Loop *loop, int index)
{
    return loop->slots[index].seconds;
}

/* Whether a call answered fmi2Warning since the last call to this; clears it. */
int loop_warned(Loop *loop)
{
    int warned = loop->warned;
    loop->warned = 0;
    return warned;
}

long loop_tick(const Loop *loop)
{
    return loop->k;
}

const Failure *loop_failure(const Loop *loop)
{
    return &loop->failure;
}

const double *loop_rows(const Loop *loop, int index, int *n_rows)
{
    *n_rows = loop->slots[index].n_rows;
    return loop->slots[index].rows;
}

/* For another thread while loop_run may be inside an FMU's step (a forced stop): the
   last tick whose rows are all recorded, and how many rows component `index` holds. A
   row of a later tick may be among them; the caller keeps the rows up to that tick. */
long loop_recorded_rows(const Loop *loop, int index, int *n_rows)
{
    long recorded = __atomic_load_n(&loop->recorded, __ATOMIC_ACQUIRE);
    *n_rows = __atomic_load_n(&loop->slots[index].n_rows, __ATOMIC_ACQUIRE);
    return recorded;
}

void loop_clear_rows(Loop *loop, int index)
{
    loop->slots[index].n_rows = 0;
}

/* The loop's own state between two ticks, as doubles (integers below 2^53 exactly): the
   tick, the settled tick, the warning flag, the visible values and each component's
   outputs in flight with the tick they become visible. Recorded rows are not part of it. */
size_t loop_state_length(const Loop *loop)
{
    size_t n = 3 + (size_t)loop->n_values;
    for (int i = 0; i < loop->n_slots; i++)
        n += 1 + (size_t)loop->slots[i].n_outputs;
    return n;
}

void loop_save(const Loop *loop, double *out)
{
    *out++ = (double)loop->k;
    *out++ = (double)loop->settled;
    *out++ = (double)loop->warned;
    memcpy(out, loop->values, (size_t)loop->n_values * sizeof(double));
    out += loop->n_values;
    for (int i = 0; i < loop->n_slots; i++) {
        const Slot *s = &loop->slots[i];
        *out++ = (double)s->pending_tick;
        memcpy(out, s->pending, (size_t)s->n_outputs * sizeof(double));
        out += s->n_outputs;
    }
}

/* Restore what loop_save wrote for a loop of the same plan; -1 if `n` or a tick does not fit. */
int loop_load(Loop *loop, const double *in, size_t n)
{
    if (n != loop_state_length(loop) || !(in[0] >= 0 && in[0] <= (double)loop->total && in[0] == floor(in[0]))
        || !(in[1] >= -1 && in[1] <= in[0] && in[1] == floor(in[1])))
        return -1;
    for (size_t i = 0, at = 3 + (size_t)loop->n_values; i < (size_t)loop->n_slots; i++) {
        double tick = in[at];
        if (!(tick >= -1 && tick <= (double)loop->total + (double)loop->slots[i].m && tick == floor(tick)))
            return -1;
        at += 1 + (size_t)loop->slots[i].n_outputs;
    }
    loop->k = (long)*in++;
    loop->settled = (long)*in++;
    loop->warned = *in++ != 0.0;
    memcpy(loop->values, in, (size_t)loop->n_values * sizeof(double));
    in += loop->n_values;
    for (int i = 0; i < loop->n_slots; i++) {
        Slot *s = &loop->slots[i];
        s->pending_tick = (long)*in++;
        memcpy(s->pending, in, (size_t)s->n_outputs * sizeof(double));
        in += s->n_outputs;
        s->n_rows = 0;
    }
    return 0;
}

static void free_groups(Group *groups, int n)
{
    for (int gi = 0; gi < n; gi++) {
        free(groups[gi].vrs);
        free(groups[gi].places);
        free(groups[gi].reals);
        free(groups[gi].ints);
    }
}

void loop_free(Loop *loop)
{
    for (int i = 0; i < loop->n_slots; i++) {
        Slot *s = &loop->slots[i];
        free_groups(s->outputs, s->n_outputs_groups);
        free_groups(s->inputs, s->n_inputs_groups);
        free_groups(s->extras, s->n_extras_groups);
        free(s->pending);
        free(s->columns);
        free(s->rows);
    }
    free(loop->slots);
    free(loop->values);
    free(loop->passes);
    free(loop);
}
