/*
 * The co-simulation master's core (docs/master_timing.md): the one declaration of what
 * `fmurig run` (through fmurig/master/stepping.py, which reads this header) and a system
 * exported as one FMU (fmurig/toolchain/export_loader.c) both call. Initialization, the tick
 * loop, termination and the snapshot of a whole system live in stepping.c only.
 */
#ifndef FMURIG_STEPPING_H
#define FMURIG_STEPPING_H
#include <stddef.h>

/* The master's algorithms, declared once: the planner, `fmurig run --algorithm` and its
   help read this list (name, then what it does). */
#define LOOP_ALGORITHMS(X) \
    X(FEEDTHROUGH, "feedthrough", "due components with direct feedthrough are visited in dependency order before the step, so their outputs are seen within the tick") \
    X(JACOBI, "jacobi", "every component steps on the outputs visible at the start of its step (libcosim's fixed-step algorithm)")
#define LOOP_ALGORITHM_ENUM(name, text, help) ALGORITHM_##name,
enum { LOOP_ALGORITHMS(LOOP_ALGORITHM_ENUM) N_ALGORITHMS };

/* The FMI types the loop moves, as the planner codes them. */
enum { REAL = 0, INTEGER = 1, BOOLEAN = 2, STRING = 3 };

/* What failed, in Failure.kind. */
enum {
    OK = 0, FAILED_GET = 1, FAILED_SET = 2, FAILED_STEP = 3, NON_FINITE = 4, FAILED_RECORD = 5,
    FAILED_SETUP = 6, FAILED_ENTER = 7, FAILED_START = 8, FAILED_EXIT = 9, FAILED_SAVE = 10,
    FAILED_RESTORE = 11, FAILED_MEMORY = 12
};

/* A component's lifecycle functions, in the order loop_functions takes them (NULL where
   the FMU has none: the state functions are optional). */
enum {
    FN_SETUP_EXPERIMENT, FN_ENTER_INITIALIZATION_MODE, FN_EXIT_INITIALIZATION_MODE, FN_TERMINATE,
    FN_SET_REAL, FN_SET_INTEGER, FN_SET_BOOLEAN, FN_SET_STRING,
    FN_GET_FMU_STATE, FN_SET_FMU_STATE, FN_FREE_FMU_STATE, FN_SERIALIZED_FMU_STATE_SIZE,
    FN_SERIALIZE_FMU_STATE, FN_DESERIALIZE_FMU_STATE, N_FUNCTIONS
};

/* slot: the component; group: the call group (or the start value's position); status: the
   FMI status; position: the output (NON_FINITE); tick: when. */
typedef struct { int slot, kind, group, status, position; long tick; double value; } Failure;

typedef struct Loop Loop;

/* -- building a loop: components, call groups, pass order ------------------------------- */
Loop *loop_new(int n_slots, int n_values, double h, int algorithm);
void loop_slot(Loop *loop, int index, void *component, void *do_step, long m, int feedthrough,
               int n_outputs, int offset, int n_columns, const int *columns, int capacity);
void loop_functions(Loop *loop, int index, void *const *functions);
int loop_group(Loop *loop, int index, int which, int type, void *function, int n,
               const unsigned *vrs, const int *places);
void loop_passes(Loop *loop, int n, const int *order);
int loop_start(Loop *loop, int index, int type, unsigned vr, double value, const char *text);

/* -- inputs driven by a signal: a table of (time, value), held or linearly interpolated
   at the tick's time, replacing the input's value or added to it (what the connection or
   the start value gives); `signal` numbers them from 0, data may be replaced between ticks */
int loop_signal(Loop *loop, int signal, long n, const double *times, const double *values, int linear,
                int additive);
int loop_drive(Loop *loop, int index, int group, int member, int signal);

/* -- initialization: setup and initialization mode, start values, propagation ---------- */
int loop_enter_initialization(Loop *loop, double start, int stop_defined, double stop);
int loop_exit_initialization(Loop *loop);

/* -- the ticks ----------------------------------------------------------------------- */
int loop_run(Loop *loop, long until);
int loop_settle(Loop *loop);
int loop_write_inputs(Loop *loop, int index);
int loop_read_outputs(Loop *loop, int index);
int loop_terminate(Loop *loop);

/* -- what a loop reports ---------------------------------------------------------------- */
long loop_tick(const Loop *loop);
long loop_total(const Loop *loop);
double loop_seconds(const Loop *loop, int index);
int loop_warned(Loop *loop);
double *loop_values(Loop *loop);
const Failure *loop_failure(const Loop *loop);
const double *loop_rows(const Loop *loop, int index, int *n_rows);
long loop_recorded_rows(const Loop *loop, int index, int *n_rows);
void loop_clear_rows(Loop *loop, int index);

/* -- the whole system's state between two ticks ---------------------------------------- */
unsigned char *loop_snapshot(Loop *loop, size_t *n);
int loop_restore(Loop *loop, const unsigned char *bytes, size_t n, int keep_span);
void loop_free_snapshot(void *bytes);
void loop_free(Loop *loop);

extern volatile int stepping_stop_requested;
#endif
