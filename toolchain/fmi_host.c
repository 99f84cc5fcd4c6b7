/*
 * fmi_host: a plain C FMI 2.0 co-simulation host, the way most FMI tools load an FMU.
 *
 * No Python is linked into or loaded by this program: each FMU's binary is dlopen'ed
 * (RTLD_LOCAL, as C/C++ tools do) and driven through its fmi2 functions alone. It reads
 * commands from standard input, one per line, and answers on standard output; slots
 * 0..15 each hold one loaded binary and at most one instance of it:
 *
 *   load S DIR IDENTIFIER          dlopen DIR/binaries/linux64/IDENTIFIER.so
 *   instantiate S NAME GUID URI [log]   fmi2Instantiate (co-simulation; debug logging
 *                                  on with "log")
 *   set S r|i|b VR VALUE           fmi2SetReal/Integer/Boolean (reals as C99 hex or decimal)
 *   record S r|i|b VR ...          variables printed by simulate
 *   simulate S START STOP STEP     setup (stop defined), initialize, then fmpy's loop:
 *                                  t_{n+1} = START + (n+1)·STEP, one doStep per interval,
 *                                  a row after initialization and after every step
 *   initialize S START STOP        setup (stop defined) and initialize, no step
 *   step S T H                     one fmi2DoStep
 *   get S r|i|b VR ...             print the values
 *   terminate S | free S | unload S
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
#include <stdarg.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "fmi2Functions.h"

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
    fmi2ValueReference recorded[3][MAX_RECORDED];
    size_t n_recorded[3];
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
    char path[8192];
    snprintf(path, sizeof path, "%s/binaries/linux64/%s.so", dir, identifier);
    slot->library = dlopen(path, RTLD_NOW | RTLD_LOCAL);
    if (!slot->library) {
        printf("status %d dlopen 4 %s\n", s, dlerror());
        return;
    }
    BIND(Instantiate) BIND(FreeInstance) BIND(SetupExperiment) BIND(EnterInitializationMode)
    BIND(ExitInitializationMode) BIND(Terminate) BIND(DoStep) BIND(GetReal) BIND(GetInteger)
    BIND(GetBoolean) BIND(SetReal) BIND(SetInteger) BIND(SetBoolean)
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

static int initialize(Slot *slot, int s, double start, double stop)
{
    return check(s, "fmi2SetupExperiment", slot->SetupExperiment(slot->instance, fmi2False, 0.0, start, fmi2True, stop))
           && check(s, "fmi2EnterInitializationMode", slot->EnterInitializationMode(slot->instance))
           && check(s, "fmi2ExitInitializationMode", slot->ExitInitializationMode(slot->instance));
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
        if (!check(s, "fmi2DoStep", slot->DoStep(slot->instance, t, next - t, fmi2True)))
            return;
        t = next;
        row(slot, s, t);
    }
    printf("ok %d simulate\n", s);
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
