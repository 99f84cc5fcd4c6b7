/*
 * The co-simulation master's core (docs/master_timing.md), declared in stepping.h: the
 * one implementation that `fmurig run` (fmurig/master/stepping.py) and a system exported
 * as one FMU (fmurig/toolchain/export_loader.c) drive.
 *
 * The caller instantiates the components and lays the plan out (call groups per FMI
 * type, value indices, pass order, start values); the core initializes them (setup,
 * initialization mode, start values, the propagation at t0), runs the ticks, terminates,
 * and takes or restores a snapshot of the whole system. Per tick, as master.py documents:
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
 * non-finite Real output stops the loop with the culprit in `Failure`; an fmi2Warning is
 * remembered for loop_warned. The loop also returns between two ticks when
 * `stepping_stop_requested` is set (by the master's signal handler, which may run inside
 * an FMU's Python call) or when a time slice of wall time has passed, so that the master
 * answers a signal promptly and stops at one consistent tick. The wall time of each
 * component's calls is summed (two clock reads per call group).
 */
#include <limits.h>
#include <math.h>
#include <stdint.h>
#include <stdlib.h>
#include <string.h>
#include <time.h>

#include "snapshot_bytes.h"
#include "stepping.h"

#define MAX_GROUPS 3
#define TIME_SLICE 0.1   /* s of wall time per loop_run call at most */
#define SNAPSHOT_MAGIC "FMRGSNP1"

volatile int stepping_stop_requested;

typedef int (*GetFunction)(void *, const unsigned *, size_t, void *);
typedef int (*SetFunction)(void *, const unsigned *, size_t, const void *);
typedef int (*DoStepFunction)(void *, double, double, int);
typedef int (*SetupFunction)(void *, int, double, double, int, double);
typedef int (*ModeFunction)(void *);
typedef int (*GetStateFunction)(void *, void **);
typedef int (*SetStateFunction)(void *, void *);
typedef int (*FreeStateFunction)(void *, void **);
typedef int (*StateSizeFunction)(void *, void *, size_t *);
typedef int (*SerializeFunction)(void *, void *, unsigned char *, size_t);
typedef int (*DeserializeFunction)(void *, const unsigned char *, size_t, void **);

typedef struct {
    int type;
    void *function;
    size_t n;
    unsigned *vrs;
    int *places;      /* outputs: output position; inputs: value index; extras: column */
    double *reals;    /* call buffer for Real */
    int *ints;        /* call buffer for Integer and Boolean */
    int n_driven;     /* inputs: members a signal drives, and which signal */
    int *driven_member, *driven_signal;
} Group;

typedef struct {
    double *times, *values;
    long n, cursor;   /* cursor: the last sample at or before the time last asked */
    int linear, additive;
} Signal;

typedef struct {
    void *component;
    DoStepFunction do_step;
    void *functions[N_FUNCTIONS];
    long m;
    int in_pass, feedthrough;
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

typedef struct { int slot, type; unsigned vr; double value; char *text; } Start;

struct Loop {
    int n_slots;
    Slot *slots;
    double *values;   /* every component's visible outputs */
    int n_values;
    int algorithm;
    int n_passes;
    int *passes;
    Start *starts;    /* applied, then dropped, by loop_exit_initialization */
    int n_starts, room_starts;
    Signal *signals;
    int n_signals;
    long total, k;
    long settled;     /* the tick whose steps 1–2 loop_settle has done, or -1 */
    long recorded;    /* the last tick whose rows every component has recorded, or -1 */
    int warned;       /* a call answered fmi2Warning since loop_warned last cleared it */
    double start, h;
    Failure failure;
};

Loop *loop_new(int n_slots, int n_values, double h, int algorithm)
{
    Loop *loop = calloc(1, sizeof(Loop));
    if (!loop)
        return NULL;
    loop->n_slots = n_slots;
    loop->slots = calloc(n_slots > 0 ? n_slots : 1, sizeof(Slot));
    loop->values = calloc(n_values > 0 ? n_values : 1, sizeof(double));
    loop->passes = malloc(sizeof(int));
    if (!loop->slots || !loop->values || !loop->passes) {
        free(loop->slots);
        free(loop->values);
        free(loop->passes);
        free(loop);
        return NULL;
    }
    loop->n_values = n_values;
    loop->algorithm = algorithm;
    loop->settled = -1;
    loop->recorded = -1;
    loop->h = h;
    return loop;
}

void loop_slot(Loop *loop, int index, void *component, void *do_step, long m, int feedthrough,
               int n_outputs, int offset, int n_columns, const int *columns, int capacity)
{
    Slot *s = &loop->slots[index];
    s->component = component;
    s->do_step = (DoStepFunction)do_step;
    s->m = m;
    s->feedthrough = feedthrough;
    s->n_outputs = n_outputs;
    s->offset = offset;
    s->pending = calloc(n_outputs > 0 ? n_outputs : 1, sizeof(double));
    s->pending_tick = -1;
    s->n_columns = n_columns;
    s->columns = malloc((n_columns > 0 ? n_columns : 1) * sizeof(int));
    if (n_columns)
        memcpy(s->columns, columns, n_columns * sizeof(int));
    s->capacity = capacity;
    s->rows = malloc((size_t)capacity * (n_columns + 1) * sizeof(double));
}

void loop_functions(Loop *loop, int index, void *const *functions)
{
    memcpy(loop->slots[index].functions, functions, sizeof loop->slots[index].functions);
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

/* The feedthrough pass order (ignored under Jacobi, which has none). */
void loop_passes(Loop *loop, int n, const int *order)
{
    if (loop->algorithm != ALGORITHM_FEEDTHROUGH)
        n = 0;
    int *passes = realloc(loop->passes, (n > 0 ? n : 1) * sizeof(int));
    if (!passes)
        return;
    loop->passes = passes;
    loop->n_passes = n;
    memcpy(loop->passes, order, n * sizeof(int));
    for (int i = 0; i < n; i++)
        loop->slots[order[i]].in_pass = 1;
}

/* A start value for loop_exit_initialization (`text` for a String, else `value`);
   returns its position, which a FAILED_START failure names, or -1 out of memory. */
int loop_start(Loop *loop, int index, int type, unsigned vr, double value, const char *text)
{
    if (loop->n_starts == loop->room_starts) {
        int room = loop->room_starts ? 2 * loop->room_starts : 16;
        Start *grown = realloc(loop->starts, (size_t)room * sizeof *grown);
        if (!grown)
            return -1;
        loop->starts = grown;
        loop->room_starts = room;
    }
    char *copy = type == STRING ? strdup(text ? text : "") : NULL;
    if (type == STRING && !copy)
        return -1;
    loop->starts[loop->n_starts] = (Start){index, type, vr, value, copy};
    return loop->n_starts++;
}

/* Sets signal `signal`'s table (copied; times strictly increasing, n = 0: not driving);
   returns 0, or -1 out of memory. */
int loop_signal(Loop *loop, int signal, long n, const double *times, const double *values, int linear,
                int additive)
{
    if (signal >= loop->n_signals) {
        Signal *grown = realloc(loop->signals, (size_t)(signal + 1) * sizeof *grown);
        if (!grown)
            return -1;
        memset(grown + loop->n_signals, 0, (size_t)(signal + 1 - loop->n_signals) * sizeof *grown);
        loop->signals = grown;
        loop->n_signals = signal + 1;
    }
    Signal *sg = &loop->signals[signal];
    double *new_times = malloc((n > 0 ? n : 1) * sizeof(double)), *new_values = malloc((n > 0 ? n : 1) * sizeof(double));
    if (!new_times || !new_values) {
        free(new_times);
        free(new_values);
        return -1;
    }
    if (n > 0) {
        memcpy(new_times, times, n * sizeof(double));
        memcpy(new_values, values, n * sizeof(double));
    }
    free(sg->times);
    free(sg->values);
    *sg = (Signal){new_times, new_values, n, 0, linear, additive};
    return 0;
}

/* Member `member` of input group `group` of component `index` takes signal `signal`. */
int loop_drive(Loop *loop, int index, int group, int member, int signal)
{
    Group *g = &loop->slots[index].inputs[group];
    int *members = realloc(g->driven_member, (size_t)(g->n_driven + 1) * sizeof(int));
    if (!members)
        return -1;
    g->driven_member = members;
    int *signals = realloc(g->driven_signal, (size_t)(g->n_driven + 1) * sizeof(int));
    if (!signals)
        return -1;
    g->driven_signal = signals;
    members[g->n_driven] = member;
    signals[g->n_driven++] = signal;
    return 0;
}

/* The signal's value at t: its first value before its first time, its last after its
   last; between, the sample at or before t (held) or the line through the two around t.
   A time within a millionth of a base step counts as reached (ticks are start + k·h). */
static double signal_at(Signal *sg, double t, double h)
{
    const double reached = t + 1e-6 * h;
    if (sg->cursor >= sg->n || sg->times[sg->cursor] > reached)
        sg->cursor = 0;   /* restored to an earlier time */
    while (sg->cursor + 1 < sg->n && sg->times[sg->cursor + 1] <= reached)
        sg->cursor++;
    long c = sg->cursor;
    if (!sg->linear || c + 1 >= sg->n || sg->times[c] >= reached)
        return sg->values[c];
    double w = (t - sg->times[c]) / (sg->times[c + 1] - sg->times[c]);
    return sg->values[c] + w * (sg->values[c + 1] - sg->values[c]);
}

static void drive(Loop *loop, Group *g, double t)
{
    for (int d = 0; d < g->n_driven; d++) {
        if (g->driven_signal[d] >= loop->n_signals)
            continue;
        Signal *sg = &loop->signals[g->driven_signal[d]];
        if (!sg->n)
            continue;
        int i = g->driven_member[d];
        double base = g->type == REAL ? g->reals[i] : (double)g->ints[i];
        double v = (sg->additive ? base : 0.0) + signal_at(sg, t, loop->h);
        if (g->type == REAL)
            g->reals[i] = v;
        else
            g->ints[i] = g->type == BOOLEAN ? v != 0.0 : (int)lround(v);
    }
}

static void drop_starts(Loop *loop)
{
    for (int i = 0; i < loop->n_starts; i++)
        free(loop->starts[i].text);
    loop->n_starts = 0;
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
        if (g->n_driven)
            drive(loop, g, loop->start + (double)loop->k * loop->h);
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

/* Setup and initialization mode for every component, in slot order: the run spans
   [start, stop] (no stop: as long as the caller steps). */
int loop_enter_initialization(Loop *loop, double start, int stop_defined, double stop)
{
    loop->start = start;
    loop->total = stop_defined ? lround((stop - start) / loop->h) : LONG_MAX / 4;
    for (int i = 0; i < loop->n_slots; i++) {
        Slot *s = &loop->slots[i];
        int status = ((SetupFunction)s->functions[FN_SETUP_EXPERIMENT])(s->component, 0, 0.0, start,
                                                                         stop_defined, stop);
        if (failing(loop, status))
            return fail(loop, i, FAILED_SETUP, 0, status);
        status = ((ModeFunction)s->functions[FN_ENTER_INITIALIZATION_MODE])(s->component);
        if (failing(loop, status))
            return fail(loop, i, FAILED_ENTER, 0, status);
    }
    return 0;
}

static int set_start(Loop *loop, const Start *st)
{
    Slot *s = &loop->slots[st->slot];
    int integer = (int)st->value, boolean = st->value != 0.0;
    const char *text = st->text;
    const void *value = st->type == REAL ? (const void *)&st->value : st->type == INTEGER ? (const void *)&integer
                        : st->type == BOOLEAN ? (const void *)&boolean : (const void *)&text;
    return ((SetFunction)s->functions[FN_SET_REAL + st->type])(s->component, &st->vr, 1, value);
}

/* The start values, then the propagation at t0: the outputs of the components without
   feedthrough, the feedthrough components in pass order (no pass order: swept once per
   component), every component's inputs and fmi2ExitInitializationMode, and the outputs
   visible at the first tick. */
int loop_exit_initialization(Loop *loop)
{
    for (int i = 0; i < loop->n_starts; i++) {
        int status = set_start(loop, &loop->starts[i]);
        if (failing(loop, status)) {
            fail(loop, loop->starts[i].slot, FAILED_START, i, status);
            drop_starts(loop);
            return -1;
        }
    }
    drop_starts(loop);
    for (int i = 0; i < loop->n_slots; i++)
        if (!loop->slots[i].feedthrough && loop_read_outputs(loop, i))
            return -1;
    if (loop->n_passes) {
        for (int p = 0; p < loop->n_passes; p++)
            if (loop_write_inputs(loop, loop->passes[p]) || loop_read_outputs(loop, loop->passes[p]))
                return -1;
    } else {
        for (int r = 0; r < loop->n_slots; r++)
            for (int i = 0; i < loop->n_slots; i++)
                if (loop->slots[i].feedthrough && (loop_write_inputs(loop, i) || loop_read_outputs(loop, i)))
                    return -1;
    }
    for (int i = 0; i < loop->n_slots; i++) {
        Slot *s = &loop->slots[i];
        if (loop_write_inputs(loop, i))
            return -1;
        int status = ((ModeFunction)s->functions[FN_EXIT_INITIALIZATION_MODE])(s->component);
        if (failing(loop, status))
            return fail(loop, i, FAILED_EXIT, 0, status);
    }
    for (int i = 0; i < loop->n_slots; i++)
        if (loop_read_outputs(loop, i))
            return -1;
    return 0;
}

/* fmi2Terminate on every component; the worst status. */
int loop_terminate(Loop *loop)
{
    int worst = 0;
    for (int i = 0; i < loop->n_slots; i++) {
        Slot *s = &loop->slots[i];
        int status = ((ModeFunction)s->functions[FN_TERMINATE])(s->component);
        worst = status > worst ? status : worst;
    }
    return worst;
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

long loop_total(const Loop *loop)
{
    return loop->total;
}

/* -- the snapshot: every component's serialized FMU state and the master's own ------------
   Layout (little-endian): magic, n_slots; per slot the length and bytes of its serialized
   FMU state; then the master's state as 64-bit words: start (bits of the double), total,
   the tick, the settled tick, the warning flag, the visible values (bits) and, per slot,
   the tick its outputs in flight become visible and those outputs (bits). Recorded rows
   are not part of it. */
static int has_state_functions(const Slot *s)
{
    for (int f = FN_GET_FMU_STATE; f <= FN_DESERIALIZE_FMU_STATE; f++)
        if (!s->functions[f])
            return 0;
    return 1;
}

/* The snapshot (free it with loop_free_snapshot), or NULL with a FAILED_SAVE failure
   (group 0: the component has no FMU state functions, 1: it could not save its state) or
   FAILED_MEMORY. */
unsigned char *loop_snapshot(Loop *loop, size_t *n)
{
    Buffer b = {NULL, 0, 0, 1};
    put(&b, SNAPSHOT_MAGIC, 8);
    put_u64(&b, (uint64_t)loop->n_slots);
    for (int i = 0; i < loop->n_slots; i++) {
        Slot *s = &loop->slots[i];
        if (!has_state_functions(s)) {
            free(b.bytes);
            fail(loop, i, FAILED_SAVE, 0, 0);
            return NULL;
        }
        void *state = NULL;
        size_t size = 0;
        int status = ((GetStateFunction)s->functions[FN_GET_FMU_STATE])(s->component, &state);
        if (status <= 1)
            status = ((StateSizeFunction)s->functions[FN_SERIALIZED_FMU_STATE_SIZE])(s->component, state, &size);
        unsigned char *bytes = status <= 1 ? malloc(size ? size : 1) : NULL;
        if (bytes)
            status = ((SerializeFunction)s->functions[FN_SERIALIZE_FMU_STATE])(s->component, state, bytes, size);
        if (state)
            ((FreeStateFunction)s->functions[FN_FREE_FMU_STATE])(s->component, &state);
        if (bytes && status <= 1) {
            put_u64(&b, size);
            put(&b, bytes, size);
        }
        free(bytes);
        if (!bytes || status > 1) {
            free(b.bytes);
            fail(loop, i, bytes ? FAILED_SAVE : FAILED_MEMORY, 1, status);
            return NULL;
        }
    }
    put_double(&b, loop->start);
    put_u64(&b, (uint64_t)loop->total);
    put_u64(&b, (uint64_t)loop->k);
    put_u64(&b, (uint64_t)(loop->settled + 1));
    put_u64(&b, (uint64_t)loop->warned);
    for (int v = 0; v < loop->n_values; v++)
        put_double(&b, loop->values[v]);
    for (int i = 0; i < loop->n_slots; i++) {
        const Slot *s = &loop->slots[i];
        put_u64(&b, (uint64_t)(s->pending_tick + 1));
        for (int v = 0; v < s->n_outputs; v++)
            put_double(&b, s->pending[v]);
    }
    if (!b.ok) {
        free(b.bytes);
        fail(loop, -1, FAILED_MEMORY, 0, 0);
        return NULL;
    }
    *n = b.n;
    return b.bytes;
}

void loop_free_snapshot(void *bytes)
{
    free(bytes);
}

/* Restore a snapshot of a loop of the same plan. Every component's part is read (and
   deserialized) and the master's part checked before anything changes: -1 then, with a
   FAILED_RESTORE failure (slot -1: the master's part; group 0: the component refused its
   part, 1: it could not set its state). -2: a component could not set its state after
   others did; the system is broken. `keep_span`: the loop keeps its own start and total
   (a run resumed to another stop time) instead of the snapshot's. */
int loop_restore(Loop *loop, const unsigned char *bytes, size_t n, int keep_span)
{
    Reader r = {bytes, n, n >= 8 && memcmp(bytes, SNAPSHOT_MAGIC, 8) == 0};
    r.at += r.ok ? 8 : 0;
    r.left -= r.ok ? 8 : 0;
    if (get_u64(&r) != (uint64_t)loop->n_slots || !r.ok)
        return fail(loop, -1, FAILED_RESTORE, 2, 0);
    void **states = calloc((size_t)(loop->n_slots > 0 ? loop->n_slots : 1), sizeof *states);
    if (!states)
        return fail(loop, -1, FAILED_MEMORY, 0, 0);
    int result = 0;
    for (int i = 0; i < loop->n_slots && !result; i++) {
        Slot *s = &loop->slots[i];
        uint64_t size = get_u64(&r);
        if (!r.ok || size > r.left) {
            result = fail(loop, -1, FAILED_RESTORE, 2, 0);
            break;
        }
        int status = has_state_functions(s)
            ? ((DeserializeFunction)s->functions[FN_DESERIALIZE_FMU_STATE])(s->component, r.at, (size_t)size, &states[i])
            : 3;
        if (status > 1)
            result = fail(loop, i, FAILED_RESTORE, 0, status);
        r.at += size;
        r.left -= size;
    }
    double start = get_double(&r);
    long total = (long)get_u64(&r), k = (long)get_u64(&r), settled = (long)get_u64(&r) - 1;
    int warned = get_u64(&r) != 0;
    long span = keep_span ? loop->total : total;
    const unsigned char *values_at = r.at;
    for (int v = 0; v < loop->n_values; v++)
        get_double(&r);
    for (int i = 0; i < loop->n_slots && r.ok; i++) {
        long pending = (long)get_u64(&r) - 1;
        if (!(pending >= -1 && pending <= total + loop->slots[i].m))
            r.ok = 0;
        for (int v = 0; v < loop->slots[i].n_outputs; v++)
            get_double(&r);
    }
    if (!result && (!r.ok || r.left || !isfinite(start) || total < 0 || k < 0 || k > span
                    || settled < -1 || settled > k || (keep_span && start != loop->start)))
        result = fail(loop, -1, FAILED_RESTORE, 2, 0);
    for (int i = 0; i < loop->n_slots && !result; i++) {
        Slot *s = &loop->slots[i];
        int status = ((SetStateFunction)s->functions[FN_SET_FMU_STATE])(s->component, states[i]);
        if (status > 1) {
            fail(loop, i, FAILED_RESTORE, 1, status);
            result = i ? -2 : -1;
        }
    }
    for (int i = 0; i < loop->n_slots; i++)
        if (states[i])
            ((FreeStateFunction)loop->slots[i].functions[FN_FREE_FMU_STATE])(loop->slots[i].component, &states[i]);
    free(states);
    if (result)
        return result;
    if (!keep_span) {
        loop->start = start;
        loop->total = total;
    }
    loop->k = k;
    loop->settled = settled;
    loop->warned = warned;
    r = (Reader){values_at, n - (size_t)(values_at - bytes), 1};
    for (int v = 0; v < loop->n_values; v++)
        loop->values[v] = get_double(&r);
    for (int i = 0; i < loop->n_slots; i++) {
        Slot *s = &loop->slots[i];
        s->pending_tick = (long)get_u64(&r) - 1;
        for (int v = 0; v < s->n_outputs; v++)
            s->pending[v] = get_double(&r);
        s->n_rows = 0;
    }
    loop->recorded = k - 1;
    return 0;
}

static void free_groups(Group *groups, int n)
{
    for (int gi = 0; gi < n; gi++) {
        free(groups[gi].vrs);
        free(groups[gi].places);
        free(groups[gi].reals);
        free(groups[gi].ints);
        free(groups[gi].driven_member);
        free(groups[gi].driven_signal);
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
    drop_starts(loop);
    free(loop->starts);
    for (int j = 0; j < loop->n_signals; j++) {
        free(loop->signals[j].times);
        free(loop->signals[j].values);
    }
    free(loop->signals);
    free(loop->slots);
    free(loop->values);
    free(loop->passes);
    free(loop);
}
