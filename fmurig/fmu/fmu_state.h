/*
 * The serialized form of an fmurig FMU state (fmi2SerializeFMUstate), shared by the FMUs'
 * status shim and the loader of exported systems:
 *
 *   "fmurigST"            8 bytes
 *   format version        u32 (STATE_FORMAT)
 *   GUID length, GUID     u32, bytes: the FMU the state belongs to
 *   machine state         u32: the FMI state-machine state the state was taken in
 *   time                  u64: the bits of the FMU's time (an IEEE double)
 *   payload length        u64
 *   payload               what the FMU itself saved
 *   CRC-32                u32 of every byte before it
 *
 * Integers are little-endian whatever the host. Reading checks every field and
 * length before it trusts it.
 */
#ifndef FMURIG_FMU_STATE_H
#define FMURIG_FMU_STATE_H

#include <math.h>
#include <stddef.h>
#include <stdint.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#define STATE_FORMAT 1u
#define STATE_HEADER_SIZE (8 + 4 + 4)

static inline uint32_t state_crc32(const unsigned char *bytes, size_t n)
{
    uint32_t crc = 0xFFFFFFFFu;
    for (size_t i = 0; i < n; i++) {
        crc ^= bytes[i];
        for (int k = 0; k < 8; k++)
            crc = (crc >> 1) ^ (0xEDB88320u & (0u - (crc & 1u)));
    }
    return ~crc;
}

static inline void put_le(unsigned char *at, uint64_t value, int n)
{
    for (int i = 0; i < n; i++)
        at[i] = (unsigned char)(value >> (8 * i));
}

static inline uint64_t get_le(const unsigned char *at, int n)
{
    uint64_t value = 0;
    for (int i = 0; i < n; i++)
        value |= (uint64_t)at[i] << (8 * i);
    return value;
}

/* Bytes needed for a payload of `n` bytes of the FMU with `guid`. */
static inline size_t state_frame_size(const char *guid, size_t n)
{
    return STATE_HEADER_SIZE + strlen(guid) + 4 + 8 + 8 + n + 4;
}

/* Write the frame into `out` (state_frame_size bytes). */
static inline void state_frame(unsigned char *out, const char *guid, unsigned machine, double time,
                        const unsigned char *payload, size_t n)
{
    size_t g = strlen(guid), at = 0;
    uint64_t bits;
    memcpy(&bits, &time, sizeof bits);
    memcpy(out, "fmurigST", 8);
    put_le(out + 8, STATE_FORMAT, 4);
    put_le(out + 12, g, 4);
    memcpy(out + 16, guid, g);
    at = 16 + g;
    put_le(out + at, machine, 4);
    put_le(out + at + 4, bits, 8);
    put_le(out + at + 12, n, 8);
    at += 20;
    if (n)
        memcpy(out + at, payload, n);
    at += n;
    put_le(out + at, state_crc32(out, at), 4);
}

/* Check a frame for the FMU with `guid`; on success the payload's place and length,
   the machine state and time. Otherwise 0 and why, in `why`. */
static inline int state_unframe(const unsigned char *in, size_t size, const char *guid, unsigned *machine,
                         double *time, const unsigned char **payload, size_t *n, char *why, size_t why_size)
{
    if (!in || size < STATE_HEADER_SIZE || memcmp(in, "fmurigST", 8) != 0) {
        snprintf(why, why_size, "the bytes are not an fmurig FMU state");
        return 0;
    }
    uint64_t version = get_le(in + 8, 4), g = get_le(in + 12, 4);
    if (version != STATE_FORMAT) {
        snprintf(why, why_size, "the state has format version %llu, this FMU reads version %u",
                 (unsigned long long)version, STATE_FORMAT);
        return 0;
    }
    /* size >= STATE_HEADER_SIZE here: compare without a subtraction that could wrap */
    if (g > size - STATE_HEADER_SIZE || size - STATE_HEADER_SIZE - g < 4 + 8 + 8 + 4) {
        snprintf(why, why_size, "the state is truncated (%zu bytes)", size);
        return 0;
    }
    size_t at = STATE_HEADER_SIZE + (size_t)g;
    uint64_t length = get_le(in + at + 12, 8);
    if (length != size - at - 20 - 4) {
        snprintf(why, why_size, "the state is truncated or extended (%zu bytes, %llu of payload declared)",
                 size, (unsigned long long)length);
        return 0;
    }
    if (state_crc32(in, size - 4) != (uint32_t)get_le(in + size - 4, 4)) {
        snprintf(why, why_size, "the state's checksum does not match: the bytes were altered");
        return 0;
    }
    if (g != strlen(guid) || memcmp(in + STATE_HEADER_SIZE, guid, (size_t)g) != 0) {
        snprintf(why, why_size, "the state belongs to the FMU with GUID %.*s, not this one (%s)",
                 (int)(g < 64 ? g : 64), (const char *)in + STATE_HEADER_SIZE, guid);
        return 0;
    }
    uint64_t bits = get_le(in + at + 4, 8);
    *machine = (unsigned)get_le(in + at, 4);
    memcpy(time, &bits, sizeof *time);
    *payload = in + at + 20;
    *n = (size_t)length;
    return 1;
}

/* An FMU state in memory: the fmi2FMUstate an fmurig binary hands out. */
#define SAVED_STATE_MAGIC 0x53524d46u

typedef struct {
    unsigned magic;
    int machine;            /* the state-machine state it was taken in */
    double time;
    size_t size;
    unsigned char *bytes;   /* what the FMU itself saved */
} SavedState;

static inline SavedState *saved_state_of(void *s)
{
    SavedState *state = (SavedState *)s;
    return state && state->magic == SAVED_STATE_MAGIC ? state : NULL;
}

/* *s (a saved state, or NULL for a new one) now holds `bytes` (taken over); NULL when
   *s is not a saved state or memory runs out (then `bytes` is freed). */
static inline SavedState *saved_state_store(void **s, int machine, double time, unsigned char *bytes, size_t n)
{
    SavedState *state = *s ? saved_state_of(*s) : (SavedState *)calloc(1, sizeof(SavedState));
    if (!state) {
        free(bytes);
        return NULL;
    }
    free(state->bytes);
    *state = (SavedState){SAVED_STATE_MAGIC, machine, time, n, bytes};
    *s = state;
    return state;
}

#endif
