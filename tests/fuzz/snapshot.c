/*
 * Fuzz target for the master core's snapshot reader (fmurig/master/stepping.c,
 * loop_restore), which reads the snapshot part of every checkpoint and of an exported
 * system's FMU state.
 *
 * A loop of two stand-in components (their state functions keep the bytes they are given
 * in a heap block of exactly that size, so AddressSanitizer stops a read past them) is
 * snapshot once; `snapshot COUNT SEED` then restores COUNT mutations of that snapshot
 * (bytes flipped, lengths and counts rewritten, cut, extended) and checks that the loop is
 * left as it was whenever the restore is refused. With -DLIBFUZZER it is a libFuzzer target.
 * Built with -fsanitize=address,undefined by tests/fmus/test_saved_state.py.
 */
#include <stdint.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "stepping.h"

typedef struct { unsigned char *bytes; size_t n; } Held;

static int setup(void *c, int a, double b, double d, int e, double f) { (void)c; (void)a; (void)b; (void)d; (void)e; (void)f; return 0; }
static int mode(void *c) { (void)c; return 0; }
static int set_values(void *c, const unsigned *vr, size_t n, const void *v) { (void)c; (void)vr; (void)n; (void)v; return 0; }
static int get_values(void *c, const unsigned *vr, size_t n, void *v) { (void)c; (void)vr; memset(v, 0, n * sizeof(double)); return 0; }
static int do_step(void *c, double t, double h, int no) { (void)c; (void)t; (void)h; (void)no; return 0; }

static int get_state(void *c, void **state)
{
    Held *h = calloc(1, sizeof *h);
    h->n = 5 + (size_t)(uintptr_t)c;
    h->bytes = malloc(h->n);
    memset(h->bytes, 'a' + (int)(uintptr_t)c, h->n);
    *state = h;
    return 0;
}

static int free_state(void *c, void **state)
{
    (void)c;
    Held *h = *state;
    if (h)
        free(h->bytes);
    free(h);
    *state = NULL;
    return 0;
}

static int state_size(void *c, void *state, size_t *n) { (void)c; *n = ((Held *)state)->n; return 0; }

static int serialize(void *c, void *state, unsigned char *bytes, size_t n)
{
    (void)c;
    memcpy(bytes, ((Held *)state)->bytes, n);
    return 0;
}

static int deserialize(void *c, const unsigned char *bytes, size_t n, void **state)
{
    (void)c;
    Held *h = calloc(1, sizeof *h);
    h->bytes = malloc(n ? n : 1);
    memcpy(h->bytes, bytes, n);   /* every byte read: a size past the buffer is caught here */
    h->n = n;
    *state = h;
    return n > 64 ? 3 : 0;        /* a component refuses what it cannot have written */
}

static int set_state(void *c, void *state) { (void)c; (void)state; return 0; }

static Loop *stand_in_loop(void)
{
    Loop *loop = loop_new(2, 3, 0.001, 0);
    void *functions[N_FUNCTIONS] = {(void *)setup, (void *)mode, (void *)mode, (void *)mode,
                                    (void *)set_values, (void *)set_values, (void *)set_values, (void *)set_values,
                                    (void *)get_state, (void *)set_state, (void *)free_state, (void *)state_size,
                                    (void *)serialize, (void *)deserialize};
    int columns[1] = {0};
    for (int i = 0; i < 2; i++) {
        loop_slot(loop, i, (void *)(uintptr_t)(i + 1), (void *)do_step, i + 1, 0, 1, i, 1, columns, 4);
        loop_functions(loop, i, functions);
        unsigned vr = 0;
        int place = 0;     /* the output's position among the slot's own outputs */
        loop_group(loop, i, 0, 0, (void *)get_values, 1, &vr, &place);
    }
    return loop;
}

static unsigned char *valid;
static size_t n_valid;
static Loop *loop;

int LLVMFuzzerTestOneInput(const uint8_t *data, size_t size)
{
    if (!loop) {
        loop = stand_in_loop();
        loop_enter_initialization(loop, 0.0, 1, 1.0);
        loop_exit_initialization(loop);
        loop_run(loop, 3);
        valid = loop_snapshot(loop, &n_valid);
    }
    unsigned char *copy = malloc(size ? size : 1);
    memcpy(copy, data, size);
    long tick = loop_tick(loop);
    if (loop_restore(loop, copy, size, 0) == -1 && loop_tick(loop) != tick)
        abort();   /* a refused snapshot changes nothing */
    free(copy);
    if (loop_restore(loop, valid, n_valid, 0) != 0)
        abort();   /* and the loop still takes its own */
    return 0;
}

#ifndef LIBFUZZER
#include "mutations.h"

int main(int argc, char **argv)
{
    long count = argc > 1 ? atol(argv[1]) : 10000;
    uint64_t x = argc > 2 ? strtoull(argv[2], NULL, 10) | 1 : 88172645463325252ULL;
    LLVMFuzzerTestOneInput((const uint8_t *)"", 0);
    unsigned char *input = malloc(n_valid + EXTRA);
    size_t n_fields = (n_valid - 8) / 8, *fields = malloc(n_fields * sizeof *fields);
    for (size_t k = 0; k < n_fields; k++)
        fields[k] = 8 + 8 * k;    /* every 8-byte word after the magic: counts, sizes, ticks */
    for (long i = 0; i < count; i++)
        LLVMFuzzerTestOneInput(input, mutate(valid, n_valid, input, fields, n_fields, 8, &x));
    free(fields);
    free(input);
    loop_free_snapshot(valid);
    loop_free(loop);
    printf("ok %ld inputs\n", count);
    return 0;
}
#endif
