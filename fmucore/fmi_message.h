/*
 * The text of an FMI logger message: its printf-style format and arguments written into
 * the array `text`. A macro, because va_start belongs to the variadic logger itself.
 * Shared by the FMUs' status shim and the loader of exported systems.
 */
#ifndef FMURIG_FMI_MESSAGE_H
#define FMURIG_FMI_MESSAGE_H

#include <stdarg.h>
#include <stdio.h>

#define FORMAT_MESSAGE(text, message)                                       \
    do {                                                                    \
        va_list args_;                                                      \
        va_start(args_, message);                                           \
        vsnprintf(text, sizeof text, (message) ? (message) : "", args_);    \
        va_end(args_);                                                      \
    } while (0)

#endif
