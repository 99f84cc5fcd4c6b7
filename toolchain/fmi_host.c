/*
 * fmi_host: a plain C FMI 2.0 co-simulation host, the way most FMI tools load an FMU.
 *
 * No Python is linked into or loaded by this program: each FMU's binary is dlopen'ed
 * (RTLD_LOCAL, as C/C++ tools do) and driven through its fmi2 functions alone. It reads
 * commands from standard input, one per line, and answers on standard output; slots
 * 0..15 each hold one loaded binary and at most one instance of it:
 *
 *   load S DIR IDENTIFIER          dlopen DIR/binaries/linux64/IDENTIFIER.so (DIR: a path
 *                                  or a file URI, for folders with spaces)
 *   instantiate S NAME GUID URI [log]   fmi2Instantiate (co-simulation; debug logging
 *                                  on with "log")
 *   set S r|i|b VR VALUE           fmi2SetReal/Integer/Boolean (reals as C99 hex or decimal)
 *   record S r|i|b VR ...          variables printed by simulate
 *   simulate S START STOP STEP     setup (stop defined), initialize, then fmpy's loop:
 *                                  t_{n+1} = START + (n+1)·STEP, one doStep per interval,
 *                                  a row after initialization and after every step; a
 *                                  step answering fmi2Discard with fmi2Terminated true ends
 *                                  the run (a row at the last successful time T, then
 *                                  "terminated S T")
 *   inputs S FILE                  inputs for simulate: lines "TIME r|i|b VR VALUE", in
 *                                  time order; each is set once the run's time reaches
 *                                  TIME (in initialization mode for TIME <= START, else
 *                                  before the step that starts there) and held
 *   initialize S START STOP        setup (stop defined) and initialize, no step
 *   step S T H                     one fmi2DoStep
 *   get S r|i|b VR ...             print the values
 *   terminate S | free S | unload S
 *   call S FUNCTION [ARGUMENTS]    any other fmi2 function with valid arguments: the slot's
 *                                  saved FMU state and byte buffer, fmi2DoStep T H,
 *                                  fmi2SetReal VR VALUE, fmi2GetReal VR; answers
 *                                  "called S FUNCTION CODE" whatever the status
 *   save S FILE | restore S FILE   fmi2GetFMUstate and fmi2SerializeFMUstate into FILE;
 *                                  FILE through fmi2DeSerializeFMUstate and fmi2SetFMUstate
 *   together S NAME GUID URI [S NAME GUID URI ...]   instantiate every slot named at the
 *                                  same moment, each from a new thread of its own
 *   time S START STOP STEP main|thread   simulate without rows on this thread or on a
 *                                  new one; answers "time S SECONDS"
 *
 * Answers: "ok S COMMAND", "null S" (instantiate refused), "row S t v...", "values S v...",
 * "status S FUNCTION CODE" for any call that did not return fmi2OK, "log INSTANCE
 * STATUS CATEGORY: MESSAGE" for the FMU's messages. Reals are printed as C99 hex floats
 * (exact). A malformed command exits with 2; an FMI call's failure does not stop the
 * script (the caller reads the statuses).
 */
#define _GNU_SOURCE
#include <dlfcn.h>
#include <math.h>
#include <pthread.h>
#include <stdarg.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <time.h>

#include "fmi2Functions.h"
#include "file_uri.h"   /* fmucore/ */

#define SLOTS 16
#define MAX_RECORDED 256

typedef struct {
    void *library;
    fmi2Component instance;
    fmi2CallbackFunctions callbacks;
    fmi2InstantiateTYPE *Instantiate;
    fmi2FreeInstanceTYPE *FreeInstance;
    fmi2SetupExperimentTYPE *SetupExperiment;
    fmi2EnterInitializationModeTYPE *EnterInitializationMode;
    fmi2ExitInitializationModeTYPE *ExitInitializationMode;
    fmi2TerminateTYPE *Terminate;
    fmi2DoStepTYPE *DoStep;
    fmi2GetRealTYPE *GetReal;
    fmi2GetIntegerTYPE *GetInteger;
    fmi2GetBooleanTYPE *GetBoolean;
    fmi2SetRealTYPE *SetReal;
    fmi2SetIntegerTYPE *SetInteger;
    fmi2SetBooleanTYPE *SetBoolean;
    /* optional: called through "call", NULL when the binary lacks them */
    fmi2ResetTYPE *Reset;
    fmi2SetDebugLoggingTYPE *SetDebugLogging;
    fmi2GetFMUstateTYPE *GetFMUstate;
    fmi2SetFMUstateTYPE *SetFMUstate;
    fmi2FreeFMUstateTYPE *FreeFMUstate;
    fmi2SerializedFMUstateSizeTYPE *SerializedFMUstateSize;
    fmi2SerializeFMUstateTYPE *SerializeFMUstate;
    fmi2DeSerializeFMUstateTYPE *DeSerializeFMUstate;
    fmi2CancelStepTYPE *CancelStep;
    fmi2GetRealStatusTYPE *GetRealStatus;
    fmi2GetBooleanStatusTYPE *GetBooleanStatus;
    fmi2FMUstate state;
    fmi2Byte *bytes;
    size_t n_bytes;
    fmi2ValueReference recorded[3][MAX_RECORDED];
    size_t n_recorded[3];
    struct Input { double time; int kind; fmi2ValueReference vr; double value; } *inputs;
    size_t n_inputs, next_input;
} Slot;

static Slot slots[SLOTS];

static void fail(const char *format, ...)
{
    va_list args;
    va_start(args, format);
    fprintf(stdout, "error ");
    vfprintf(stdout, format, args);
    fprintf(stdout, "\n");
    va_end(args);
    exit(2);
}

static void logger(fmi2ComponentEnvironment env, fmi2String instance, fmi2Status status,
                   fmi2String category, fmi2String message, ...)
{
    (void)env;
    char text[8192];
    va_list args;
    va_start(args, message);
    vsnprintf(text, sizeof text, message ? message : "", args);
    va_end(args);
    for (char *c = text; *c; c++)
        if (*c == '\n')
            *c = ' ';
    printf("log %s %d %s: %s\n", instance ? instance : "", (int)status, category ? category : "", text);
    fflush(stdout);
}

static int check(int s, const char *function, fmi2Status status)
{
    if (status != fmi2OK)
        printf("status %d %s %d\n", s, function, (int)status);
    return status <= fmi2Warning;
}

static int kind_of(const char *word)
{
    if (!strcmp(word, "r"))
        return 0;
    if (!strcmp(word, "i"))
        return 1;
    if (!strcmp(word, "b"))
        return 2;
    fail("type must be r, i or b, not '%s'", word);
    return -1;
}

static Slot *slot_at(const char *word, int *s)
{
    char *end;
    long index = strtol(word, &end, 10);
    if (*end || index < 0 || index >= SLOTS)
        fail("no slot '%s'", word);
    *s = (int)index;
    return &slots[index];
}

static Slot *instance_at(const char *word, int *s)
{
    Slot *slot = slot_at(word, s);
    if (!slot->instance)
        fail("slot %d has no instance", *s);
    return slot;
}

#define BIND(name)                                                                  \
    if (!(slot->name = (fmi2##name##TYPE *)dlsym(slot->library, "fmi2" #name)))     \
        fail("%s has no fmi2" #name, path);

static void load(int s, Slot *slot, const char *dir, const char *identifier)
{
    if (slot->library)
        fail("slot %d is loaded", s);
    char path[8192], folder[4096];
    if (!strncmp(dir, "file:", 5)) {
        if (!resource_folder(dir, folder, sizeof folder))
            fail("'%s' is not a file URI", dir);
        dir = folder;
    }
    snprintf(path, sizeof path, "%s/binaries/linux64/%s.so", dir, identifier);
    slot->library = dlopen(path, RTLD_NOW | RTLD_LOCAL);
    if (!slot->library) {
        printf("status %d dlopen 4 %s\n", s, dlerror());
        return;
    }
    BIND(Instantiate) BIND(FreeInstance) BIND(SetupExperiment) BIND(EnterInitializationMode)
    BIND(ExitInitializationMode) BIND(Terminate) BIND(DoStep) BIND(GetReal) BIND(GetInteger)
    BIND(GetBoolean) BIND(SetReal) BIND(SetInteger) BIND(SetBoolean)
    *(void **)&slot->Reset = dlsym(slot->library, "fmi2Reset");
    *(void **)&slot->SetDebugLogging = dlsym(slot->library, "fmi2SetDebugLogging");
    *(void **)&slot->GetFMUstate = dlsym(slot->library, "fmi2GetFMUstate");
    *(void **)&slot->SetFMUstate = dlsym(slot->library, "fmi2SetFMUstate");
    *(void **)&slot->FreeFMUstate = dlsym(slot->library, "fmi2FreeFMUstate");
    *(void **)&slot->SerializedFMUstateSize = dlsym(slot->library, "fmi2SerializedFMUstateSize");
    *(void **)&slot->SerializeFMUstate = dlsym(slot->library, "fmi2SerializeFMUstate");
    *(void **)&slot->DeSerializeFMUstate = dlsym(slot->library, "fmi2DeSerializeFMUstate");
    *(void **)&slot->CancelStep = dlsym(slot->library, "fmi2CancelStep");
    *(void **)&slot->GetRealStatus = dlsym(slot->library, "fmi2GetRealStatus");
    *(void **)&slot->GetBooleanStatus = dlsym(slot->library, "fmi2GetBooleanStatus");
    printf("ok %d load\n", s);
}

static void print_values(Slot *slot, int s, int kind, const fmi2ValueReference *vr, size_t n)
{
    fmi2Real reals[MAX_RECORDED];
    fmi2Integer integers[MAX_RECORDED];
    fmi2Boolean booleans[MAX_RECORDED];
    if (!n)
        return;
    if (kind == 0 && check(s, "fmi2GetReal", slot->GetReal(slot->instance, vr, n, reals)))
        for (size_t i = 0; i < n; i++)
            printf(" %a", reals[i]);
    if (kind == 1 && check(s, "fmi2GetInteger", slot->GetInteger(slot->instance, vr, n, integers)))
        for (size_t i = 0; i < n; i++)
            printf(" %d", integers[i]);
    if (kind == 2 && check(s, "fmi2GetBoolean", slot->GetBoolean(slot->instance, vr, n, booleans)))
        for (size_t i = 0; i < n; i++)
            printf(" %d", booleans[i] ? 1 : 0);
}

static void row(Slot *slot, int s, double t)
{
    printf("row %d %a", s, t);
    for (int kind = 0; kind < 3; kind++)
        print_values(slot, s, kind, slot->recorded[kind], slot->n_recorded[kind]);
    printf("\n");
}

static int close_to(double a, double b)
{
    return fabs(a - b) <= 1e-9 * fmax(fabs(a), fabs(b));   /* Python's math.isclose */
}

/* the inputs whose time has come (TIME <= t), each set once */
static int apply_inputs(Slot *slot, int s, double t)
{
    for (; slot->next_input < slot->n_inputs; slot->next_input++) {
        struct Input *in = &slot->inputs[slot->next_input];
        if (in->time > t && !close_to(in->time, t))
            break;
        fmi2Status status;
        if (in->kind == 0) {
            status = slot->SetReal(slot->instance, &in->vr, 1, &in->value);
        } else if (in->kind == 1) {
            fmi2Integer value = (fmi2Integer)in->value;
            status = slot->SetInteger(slot->instance, &in->vr, 1, &value);
        } else {
            fmi2Boolean value = in->value != 0.0;
            status = slot->SetBoolean(slot->instance, &in->vr, 1, &value);
        }
        if (!check(s, in->kind == 0 ? "fmi2SetReal" : in->kind == 1 ? "fmi2SetInteger" : "fmi2SetBoolean", status))
            return 0;
    }
    return 1;
}

static int initialize(Slot *slot, int s, double start, double stop)
{
    slot->next_input = 0;
    return check(s, "fmi2SetupExperiment", slot->SetupExperiment(slot->instance, fmi2False, 0.0, start, fmi2True, stop))
           && check(s, "fmi2EnterInitializationMode", slot->EnterInitializationMode(slot->instance))
           && apply_inputs(slot, s, start)
           && check(s, "fmi2ExitInitializationMode", slot->ExitInitializationMode(slot->instance));
}

/* after fmi2Discard: whether the FMU asks to end the simulation, and when it got to */
static int terminated(Slot *slot, double *last)
{
    fmi2Boolean yes = fmi2False;
    if (!slot->GetBooleanStatus || slot->GetBooleanStatus(slot->instance, fmi2Terminated, &yes) != fmi2OK || !yes)
        return 0;
    if (slot->GetRealStatus)
        slot->GetRealStatus(slot->instance, fmi2LastSuccessfulTime, last);
    return 1;
}

static void simulate(Slot *slot, int s, double start, double stop, double step)
{
    if (!initialize(slot, s, start, stop))
        return;
    double t = start;
    row(slot, s, t);
    for (long n = 1; !(t > stop || close_to(t, stop)); n++) {
        double next = start + n * step;
        if (next > stop && !close_to(next, stop))
            next = stop;
        if (n > 1 && !apply_inputs(slot, s, t))
            return;
        fmi2Status status = slot->DoStep(slot->instance, t, next - t, fmi2True);
        double last = t;
        if (status == fmi2Discard && terminated(slot, &last)) {
            if (last > t && !close_to(last, t))
                row(slot, s, last);     /* the values at the last successful time are valid */
            printf("terminated %d %a\n", s, last);
            printf("ok %d simulate\n", s);
            return;
        }
        if (!check(s, "fmi2DoStep", status))
            return;
        t = next;
        row(slot, s, t);
    }
    printf("ok %d simulate\n", s);
}

static void read_inputs(Slot *slot, int s, const char *path)
{
    FILE *file = fopen(path, "r");
    if (!file)
        fail("cannot read inputs file '%s'", path);
    char line[1024], kind[8];
    double time, value;
    unsigned vr;
    free(slot->inputs);
    slot->inputs = NULL;
    slot->n_inputs = slot->next_input = 0;
    size_t capacity = 0;
    while (fgets(line, sizeof line, file)) {
        if (sscanf(line, "%lf %7s %u %lf", &time, kind, &vr, &value) != 4)
            fail("inputs file '%s': '%s' is not TIME KIND VR VALUE", path, line);
        if (slot->n_inputs == capacity) {
            capacity = capacity ? 2 * capacity : 64;
            slot->inputs = realloc(slot->inputs, capacity * sizeof *slot->inputs);
        }
        slot->inputs[slot->n_inputs++] = (struct Input){time, kind_of(kind), vr, value};
    }
    fclose(file);
    printf("ok %d inputs\n", s);
}

static fmi2ValueReference reference(const char *word)
{
    char *end;
    unsigned long vr = strtoul(word, &end, 10);
    if (*end || !*word)
        fail("'%s' is not a value reference", word);
    return (fmi2ValueReference)vr;
}

static double real_number(const char *word)
{
    char *end;
    double value = strtod(word, &end);
    if (*end || !*word)
        fail("'%s' is not a number", word);
    return value;
}

/* -- calls with valid arguments, for the state machine's table ---------------------- */
static fmi2Status call(Slot *slot, char **args, size_t n_args, const char *function)
{
    fmi2Component c = slot->instance;
    if (!strcmp(function, "fmi2SetupExperiment"))
        return slot->SetupExperiment(c, fmi2False, 0.0, n_args ? real_number(args[0]) : 0.0, fmi2False, 0.0);
    if (!strcmp(function, "fmi2EnterInitializationMode"))
        return slot->EnterInitializationMode(c);
    if (!strcmp(function, "fmi2ExitInitializationMode"))
        return slot->ExitInitializationMode(c);
    if (!strcmp(function, "fmi2Terminate"))
        return slot->Terminate(c);
    if (!strcmp(function, "fmi2DoStep") && n_args == 2)
        return slot->DoStep(c, real_number(args[0]), real_number(args[1]), fmi2True);
    if (!strcmp(function, "fmi2GetReal")) {
        fmi2ValueReference vr = n_args ? reference(args[0]) : 0;
        fmi2Real value;
        return slot->GetReal(c, &vr, n_args ? 1 : 0, &value);
    }
    if (!strcmp(function, "fmi2SetReal") && n_args == 2) {
        fmi2ValueReference vr = reference(args[0]);
        fmi2Real value = real_number(args[1]);
        return slot->SetReal(c, &vr, 1, &value);
    }
    if (!strcmp(function, "fmi2Reset") && slot->Reset)
        return slot->Reset(c);
    if (!strcmp(function, "fmi2SetDebugLogging") && slot->SetDebugLogging)
        return slot->SetDebugLogging(c, fmi2False, 0, NULL);
    if (!strcmp(function, "fmi2CancelStep") && slot->CancelStep)
        return slot->CancelStep(c);
    if (!strcmp(function, "fmi2GetRealStatus") && slot->GetRealStatus) {
        fmi2Real value;
        return slot->GetRealStatus(c, fmi2LastSuccessfulTime, &value);
    }
    if (!strcmp(function, "fmi2GetFMUstate") && slot->GetFMUstate)
        return slot->GetFMUstate(c, &slot->state);
    if (!strcmp(function, "fmi2SetFMUstate") && slot->SetFMUstate)
        return slot->SetFMUstate(c, slot->state);
    if (!strcmp(function, "fmi2FreeFMUstate") && slot->FreeFMUstate)
        return slot->FreeFMUstate(c, &slot->state);
    if (!strcmp(function, "fmi2SerializedFMUstateSize") && slot->SerializedFMUstateSize)
        return slot->SerializedFMUstateSize(c, slot->state, &slot->n_bytes);
    if (!strcmp(function, "fmi2SerializeFMUstate") && slot->SerializeFMUstate) {
        free(slot->bytes);
        slot->bytes = malloc(slot->n_bytes ? slot->n_bytes : 1);
        return slot->SerializeFMUstate(c, slot->state, slot->bytes, slot->n_bytes);
    }
    if (!strcmp(function, "fmi2DeSerializeFMUstate") && slot->DeSerializeFMUstate)
        return slot->DeSerializeFMUstate(c, slot->bytes, slot->n_bytes, &slot->state);
    fail("cannot call '%s' with %zu arguments", function, n_args);
    return fmi2Fatal;
}

static void save_state(Slot *slot, int s, const char *file)
{
    fmi2FMUstate state = NULL;
    size_t size = 0;
    if (!check(s, "fmi2GetFMUstate", slot->GetFMUstate(slot->instance, &state))
        || !check(s, "fmi2SerializedFMUstateSize", slot->SerializedFMUstateSize(slot->instance, state, &size)))
        return;
    fmi2Byte *bytes = malloc(size ? size : 1);
    FILE *out = fopen(file, "wb");
    if (check(s, "fmi2SerializeFMUstate", slot->SerializeFMUstate(slot->instance, state, bytes, size)) && out
        && fwrite(bytes, 1, size, out) == size)
        printf("ok %d save\n", s);
    if (out)
        fclose(out);
    free(bytes);
    check(s, "fmi2FreeFMUstate", slot->FreeFMUstate(slot->instance, &state));
}

static void restore_state(Slot *slot, int s, const char *file)
{
    FILE *in = fopen(file, "rb");
    if (!in)
        fail("cannot read %s", file);
    size_t size = 0, room = 1 << 16;
    fmi2Byte *bytes = malloc(room);
    for (size_t got; (got = fread(bytes + size, 1, room - size, in)) > 0;)
        if ((size += got) == room)
            bytes = realloc(bytes, room *= 2);
    fclose(in);
    fmi2FMUstate state = NULL;
    if (check(s, "fmi2DeSerializeFMUstate", slot->DeSerializeFMUstate(slot->instance, bytes, size, &state))) {
        if (check(s, "fmi2SetFMUstate", slot->SetFMUstate(slot->instance, state)))
            printf("ok %d restore\n", s);
        check(s, "fmi2FreeFMUstate", slot->FreeFMUstate(slot->instance, &state));
    }
    free(bytes);
}

/* -- threads ---------------------------------------------------------------------- */
typedef struct {
    Slot *slot;
    const char *name, *guid, *uri;
    pthread_barrier_t *barrier;
    double start, stop, step, seconds;
} Job;

static void *instantiate_job(void *argument)
{
    Job *job = argument;
    pthread_barrier_wait(job->barrier);
    job->slot->instance = job->slot->Instantiate(job->name, fmi2CoSimulation, job->guid, job->uri,
                                                 &job->slot->callbacks, fmi2False, fmi2False);
    return NULL;
}

static double seconds_now(void)
{
    struct timespec ts;
    clock_gettime(CLOCK_MONOTONIC, &ts);
    return ts.tv_sec + 1e-9 * ts.tv_nsec;
}

/* simulate's loop without rows */
static void *time_job(void *argument)
{
    Job *job = argument;
    Slot *slot = job->slot;
    double began = seconds_now(), t = job->start;
    job->seconds = -1.0;
    if (!initialize(slot, 0, job->start, job->stop))
        return NULL;
    for (long n = 1; !(t > job->stop || close_to(t, job->stop)); n++) {
        double next = job->start + n * job->step;
        if (next > job->stop && !close_to(next, job->stop))
            next = job->stop;
        if (slot->DoStep(slot->instance, t, next - t, fmi2True) > fmi2Warning)
            return NULL;
        t = next;
    }
    job->seconds = seconds_now() - began;
    return NULL;
}

static Slot *loaded_at(const char *word, int *s)
{
    Slot *slot = slot_at(word, s);
    if (!slot->library)
        fail("slot %d is not loaded", *s);
    if (slot->instance)
        fail("slot %d has an instance", *s);
    slot->callbacks = (fmi2CallbackFunctions){logger, calloc, free, NULL, NULL};
    return slot;
}

int main(void)
{
    char line[16384];
    while (fgets(line, sizeof line, stdin)) {
        char *words[MAX_RECORDED + 4];
        size_t n = 0;
        for (char *save = NULL, *w = strtok_r(line, " \t\r\n", &save); w && n < MAX_RECORDED + 4;
             w = strtok_r(NULL, " \t\r\n", &save))
            words[n++] = w;
        if (!n || words[0][0] == '#')
            continue;
        const char *command = words[0];
        int s;
        if (n < 2)
            fail("'%s' needs a slot", command);
        if (!strcmp(command, "load") && n == 4) {
            Slot *slot = slot_at(words[1], &s);
            load(s, slot, words[2], words[3]);
        } else if (!strcmp(command, "instantiate") && (n == 5 || (n == 6 && !strcmp(words[5], "log")))) {
            Slot *slot = slot_at(words[1], &s);
            if (!slot->library)
                fail("slot %d is not loaded", s);
            if (slot->instance)
                fail("slot %d has an instance", s);
            slot->callbacks = (fmi2CallbackFunctions){logger, calloc, free, NULL, NULL};
            slot->instance = slot->Instantiate(words[2], fmi2CoSimulation, words[3], words[4],
                                               &slot->callbacks, fmi2False, n == 6 ? fmi2True : fmi2False);
            printf(slot->instance ? "ok %d instantiate\n" : "null %d\n", s);
        } else if (!strcmp(command, "set") && n == 5) {
            Slot *slot = instance_at(words[1], &s);
            fmi2ValueReference vr = reference(words[3]);
            int kind = kind_of(words[2]);
            if (kind == 0) {
                fmi2Real v = real_number(words[4]);
                check(s, "fmi2SetReal", slot->SetReal(slot->instance, &vr, 1, &v));
            } else if (kind == 1) {
                fmi2Integer v = (fmi2Integer)strtol(words[4], NULL, 10);
                check(s, "fmi2SetInteger", slot->SetInteger(slot->instance, &vr, 1, &v));
            } else {
                fmi2Boolean v = strtol(words[4], NULL, 10) ? fmi2True : fmi2False;
                check(s, "fmi2SetBoolean", slot->SetBoolean(slot->instance, &vr, 1, &v));
            }
        } else if (!strcmp(command, "record") && n >= 3) {
            Slot *slot = slot_at(words[1], &s);
            int kind = kind_of(words[2]);
            for (size_t i = 3; i < n && slot->n_recorded[kind] < MAX_RECORDED; i++)
                slot->recorded[kind][slot->n_recorded[kind]++] = reference(words[i]);
        } else if (!strcmp(command, "simulate") && n == 5) {
            Slot *slot = instance_at(words[1], &s);
            simulate(slot, s, real_number(words[2]), real_number(words[3]), real_number(words[4]));
        } else if (!strcmp(command, "inputs") && n == 3) {
            Slot *slot = slot_at(words[1], &s);
            read_inputs(slot, s, words[2]);
        } else if (!strcmp(command, "initialize") && n == 4) {
            Slot *slot = instance_at(words[1], &s);
            if (initialize(slot, s, real_number(words[2]), real_number(words[3])))
                printf("ok %d initialize\n", s);
        } else if (!strcmp(command, "step") && n == 4) {
            Slot *slot = instance_at(words[1], &s);
            if (check(s, "fmi2DoStep", slot->DoStep(slot->instance, real_number(words[2]),
                                                   real_number(words[3]), fmi2True)))
                printf("ok %d step\n", s);
        } else if (!strcmp(command, "get") && n >= 4) {
            Slot *slot = instance_at(words[1], &s);
            int kind = kind_of(words[2]);
            fmi2ValueReference vr[MAX_RECORDED];
            for (size_t i = 3; i < n; i++)
                vr[i - 3] = reference(words[i]);
            printf("values %d", s);
            print_values(slot, s, kind, vr, n - 3);
            printf("\n");
        } else if (!strcmp(command, "terminate") && n == 2) {
            Slot *slot = instance_at(words[1], &s);
            if (check(s, "fmi2Terminate", slot->Terminate(slot->instance)))
                printf("ok %d terminate\n", s);
        } else if (!strcmp(command, "free") && n == 2) {
            Slot *slot = instance_at(words[1], &s);
            slot->FreeInstance(slot->instance);
            slot->instance = NULL;
            memset(slot->n_recorded, 0, sizeof slot->n_recorded);
            printf("ok %d free\n", s);
        } else if (!strcmp(command, "call") && n >= 3) {
            Slot *slot = instance_at(words[1], &s);
            printf("called %d %s %d\n", s, words[2], (int)call(slot, words + 3, n - 3, words[2]));
        } else if ((!strcmp(command, "save") || !strcmp(command, "restore")) && n == 3) {
            Slot *slot = instance_at(words[1], &s);
            if (!slot->GetFMUstate || !slot->SerializeFMUstate || !slot->DeSerializeFMUstate)
                fail("slot %d: the FMU has no FMU state functions", s);
            (command[0] == 's' ? save_state : restore_state)(slot, s, words[2]);
        } else if (!strcmp(command, "together") && n >= 5 && (n - 1) % 4 == 0) {
            size_t count = (n - 1) / 4;
            pthread_barrier_t barrier;
            pthread_barrier_init(&barrier, NULL, (unsigned)count);
            Job jobs[SLOTS];
            pthread_t threads[SLOTS];
            int numbers[SLOTS];
            if (count > SLOTS)
                fail("together: at most %d slots", SLOTS);
            for (size_t j = 0; j < count; j++)
                jobs[j] = (Job){loaded_at(words[1 + 4 * j], &numbers[j]), words[2 + 4 * j], words[3 + 4 * j],
                                words[4 + 4 * j], &barrier, 0, 0, 0, 0};
            for (size_t j = 0; j < count; j++)
                pthread_create(&threads[j], NULL, instantiate_job, &jobs[j]);
            for (size_t j = 0; j < count; j++)
                pthread_join(threads[j], NULL);
            pthread_barrier_destroy(&barrier);
            for (size_t j = 0; j < count; j++)
                printf(jobs[j].slot->instance ? "ok %d instantiate\n" : "null %d\n", numbers[j]);
        } else if (!strcmp(command, "time") && n == 6 && (!strcmp(words[5], "main") || !strcmp(words[5], "thread"))) {
            Job job = {instance_at(words[1], &s), NULL, NULL, NULL, NULL, real_number(words[2]),
                       real_number(words[3]), real_number(words[4]), 0};
            if (!strcmp(words[5], "main")) {
                time_job(&job);
            } else {
                pthread_t thread;
                pthread_create(&thread, NULL, time_job, &job);
                pthread_join(thread, NULL);
            }
            printf("time %d %.9f\n", s, job.seconds);
        } else if (!strcmp(command, "unload") && n == 2) {
            Slot *slot = slot_at(words[1], &s);
            if (!slot->library || slot->instance)
                fail("slot %d: unload needs a loaded library and no instance", s);
            if (dlclose(slot->library))
                printf("status %d dlclose 4 %s\n", s, dlerror());
            memset(slot, 0, sizeof *slot);
            printf("ok %d unload\n", s);
        } else {
            fail("cannot read '%s' with %zu words", command, n);
        }
        fflush(stdout);
    }
    return 0;
}
