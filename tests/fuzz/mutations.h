/*
 * The mutations the fuzz targets' own drivers apply to a valid input (without libFuzzer):
 * bytes flipped, a length or count field rewritten, the input cut, or extended with
 * random bytes. A seeded xorshift generator makes each run repeatable.
 */
#ifndef FMURIG_FUZZ_MUTATIONS_H
#define FMURIG_FUZZ_MUTATIONS_H
#include <stdint.h>
#include <string.h>

#define EXTRA 64   /* bytes an input may grow by: the room the caller leaves after it */

static uint64_t next(uint64_t *x)
{
    *x ^= *x << 13;
    *x ^= *x >> 7;
    *x ^= *x << 17;
    return *x;
}

/* One mutation of `valid` (n bytes) into `input` (n + EXTRA bytes of room); `fields` are
   the offsets of the little-endian length fields, each `width` bytes. Its size. */
static size_t mutate(const unsigned char *valid, size_t n, unsigned char *input, const size_t *fields,
                     size_t n_fields, int width, uint64_t *x)
{
    size_t size = n;
    memcpy(input, valid, n);
    switch (next(x) % 4) {
    case 0:
        for (int k = 0; k < 1 + (int)(next(x) % 4); k++)
            input[next(x) % n] ^= (unsigned char)next(x);
        break;
    case 1: {
        size_t at = fields[next(x) % n_fields];
        uint64_t value = next(x) >> (next(x) % 64);
        for (int b = 0; b < width; b++)
            input[at + b] = (unsigned char)(value >> (8 * b));
        break;
    }
    case 2:
        size = next(x) % n;
        break;
    default:
        size = n + next(x) % EXTRA;
        for (size_t k = n; k < size; k++)
            input[k] = (unsigned char)next(x);
    }
    return size;
}
#endif
