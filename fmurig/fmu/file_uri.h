/*
 * The folder a resource location names: a file URI (file:///p, file://localhost/p,
 * file:/p; percent-encoded) or a plain absolute path, and the URI of a path. Shared by the FMUs' status shim and
 * the loader of exported systems.
 */
#ifndef FMURIG_FILE_URI_H
#define FMURIG_FILE_URI_H

#include <ctype.h>
#include <stddef.h>
#include <string.h>

static inline int hex_digit(int c)
{
    return isdigit(c) ? c - '0' : tolower(c) - 'a' + 10;
}

static inline int resource_folder(const char *location, char *folder, size_t size)
{
    const char *p = location;
    if (strncmp(p, "file://localhost/", 17) == 0)
        p += 16;
    else if (strncmp(p, "file:///", 8) == 0)
        p += 7;
    else if (strncmp(p, "file:/", 6) == 0)
        p += 5;
    if (*p != '/')
        return 0;
    size_t n = 0;
    for (; *p && n + 1 < size; p++) {
        if (p[0] == '%' && isxdigit((unsigned char)p[1]) && isxdigit((unsigned char)p[2])) {
            folder[n++] = (char)(hex_digit((unsigned char)p[1]) * 16 + hex_digit((unsigned char)p[2]));
            p += 2;
        } else {
            folder[n++] = *p;
        }
    }
    folder[n] = '\0';
    while (n > 1 && folder[n - 1] == '/')
        folder[--n] = '\0';
    return *p == '\0';
}

/* The file URI of an absolute `path`, every byte but unreserved ones and '/' as %XX, so
   that decoding it once gives the path back whatever its characters ('%', ' ', UTF-8). */
static inline int file_uri(const char *path, char *uri, size_t size)
{
    static const char hex[] = "0123456789ABCDEF";
    size_t n = 0;
    if (size < 8 || path[0] != '/')
        return 0;
    memcpy(uri, "file://", 7);
    n = 7;
    for (const unsigned char *p = (const unsigned char *)path; *p; p++) {
        if (n + 4 > size)
            return 0;
        if ((*p >= 'a' && *p <= 'z') || (*p >= 'A' && *p <= 'Z') || (*p >= '0' && *p <= '9')
            || strchr("/-._~", *p)) {
            uri[n++] = (char)*p;
        } else {
            uri[n++] = '%';
            uri[n++] = hex[*p >> 4];
            uri[n++] = hex[*p & 15];
        }
    }
    uri[n] = '\0';
    return 1;
}

#endif
