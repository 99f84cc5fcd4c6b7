/*
 * Little-endian bytes for the master's snapshots: a growing buffer to write and a reader
 * that stops at the end (`ok` cleared, zeros read) instead of reading past it. Shared by
 * the core (stepping.c) and the exported systems' loader (fmurig/toolchain/export_loader.c).
 */
#ifndef FMURIG_SNAPSHOT_BYTES_H
#define FMURIG_SNAPSHOT_BYTES_H
#include <stdint.h>
#include <stdlib.h>
#include <string.h>

typedef struct { unsigned char *bytes; size_t n, room; int ok; } Buffer;
typedef struct { const unsigned char *at; size_t left; int ok; } Reader;

static inline void put(Buffer *b, const void *data, size_t n)
{
    if (!b->ok)
        return;
    if (b->n + n > b->room) {
        size_t room = b->room ? b->room : 4096;
        while (room < b->n + n)
            room *= 2;
        unsigned char *grown = realloc(b->bytes, room);
        if (!grown) {
            b->ok = 0;
            return;
        }
        b->bytes = grown;
        b->room = room;
    }
    memcpy(b->bytes + b->n, data, n);
    b->n += n;
}

static inline void put_u64(Buffer *b, uint64_t value)
{
    unsigned char at[8];
    for (int i = 0; i < 8; i++)
        at[i] = (unsigned char)(value >> (8 * i));
    put(b, at, 8);
}

static inline void put_double(Buffer *b, double value)
{
    uint64_t bits;
    memcpy(&bits, &value, sizeof bits);
    put_u64(b, bits);
}

static inline uint64_t get_u64(Reader *r)
{
    if (!r->ok || r->left < 8) {
        r->ok = 0;
        return 0;
    }
    uint64_t value = 0;
    for (int i = 0; i < 8; i++)
        value |= (uint64_t)r->at[i] << (8 * i);
    r->at += 8;
    r->left -= 8;
    return value;
}

static inline double get_double(Reader *r)
{
    uint64_t bits = get_u64(r);
    double value;
    memcpy(&value, &bits, sizeof value);
    return value;
}
#endif
