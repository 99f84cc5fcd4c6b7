/*
 * Fuzz target for the FMU-state frame reader (fmurig/fmu/fmu_state.h), the parser every
 * fmurig binary runs on the bytes of fmi2DeSerializeFMUstate.
 *
 * Built with AddressSanitizer and UndefinedBehaviorSanitizer by tests/fmus/test_saved_state.py:
 * each input is copied into a heap block of exactly its size, so a read past it stops the
 * program. With libFuzzer (clang -fsanitize=fuzzer,address,undefined -DLIBFUZZER) it is a
 * libFuzzer target; otherwise `state_frame COUNT SEED` runs the crafted inputs of the
 * issue (21-, 24- and 36-byte frames declaring a GUID longer than they are) and COUNT
 * mutations of a valid frame (bytes flipped, lengths changed, cut, extended).
 */
#include <stdint.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "fmu_state.h"

static const char GUID[] = "{8c4e810f-3df3-4a00-8276-176fa3c9f000}";

int LLVMFuzzerTestOneInput(const uint8_t *data, size_t size)
{
    unsigned char *copy = malloc(size ? size : 1);
    if (!copy)
        return 0;
    memcpy(copy, data, size);
    unsigned machine;
    double time;
    const unsigned char *payload;
    size_t n;
    char why[256];
    if (state_unframe(copy, size, GUID, &machine, &time, &payload, &n, why, sizeof why)) {
        volatile unsigned char sum = 0;   /* touch every payload byte: it must lie inside */
        for (size_t i = 0; i < n; i++)
            sum ^= payload[i];
        if (payload < copy || payload + n > copy + size)
            abort();
    }
    free(copy);
    return 0;
}

#ifndef LIBFUZZER
#include "mutations.h"

int main(int argc, char **argv)
{
    long count = argc > 1 ? atol(argv[1]) : 10000;
    uint64_t x = argc > 2 ? strtoull(argv[2], NULL, 10) | 1 : 88172645463325252ULL;
    for (size_t size = 16; size <= 40; size++) {   /* the crafted frames: GUID lengths past the end */
        unsigned char crafted[40] = "fmurigST";
        put_le(crafted + 8, STATE_FORMAT, 4);
        for (uint32_t g = (uint32_t)size - 16; g <= size + 4; g++) {
            put_le(crafted + 12, g, 4);
            LLVMFuzzerTestOneInput(crafted, size);
        }
        put_le(crafted + 12, 0xFFFFFFFFu, 4);
        LLVMFuzzerTestOneInput(crafted, size);
    }
    const unsigned char payload[] = "[1,[[\"x\",1.5]]]";
    size_t valid = state_frame_size(GUID, sizeof payload);
    unsigned char *frame = malloc(valid), *input = malloc(valid + EXTRA);
    state_frame(frame, GUID, 4, 0.25, payload, sizeof payload);
    const size_t fields[] = {12, 16 + strlen(GUID) + 12};   /* the GUID's and the payload's lengths */
    for (long i = 0; i < count; i++)
        LLVMFuzzerTestOneInput(input, mutate(frame, valid, input, fields, 2, 4, &x));
    LLVMFuzzerTestOneInput(frame, valid);
    free(frame);
    free(input);
    printf("ok %ld inputs\n", count);
    return 0;
}
#endif
