/*
 * The text of an FMI logger message: its printf-style format and arguments written into
 * the array `text`. A macro, because va_start belongs to the variadic logger itself.
 * Shared by the FMUs' status shim and the loader of exported systems, as is send_message.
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

/* A message of the binary itself to the host's logger, passed finished (hosts such as
   FMPy print the message as it is, without formatting it). The includer has
   fmi2Functions.h. */
static inline void send_message(const fmi2CallbackFunctions *host, const char *instance, fmi2Status status,
                                const char *format, va_list args)
{
    if (!host->logger)
        return;
    char text[4096];
    vsnprintf(text, sizeof text, format, args);
    host->logger(host->componentEnvironment, instance, status,
                 status >= fmi2Error ? "logStatusError" : "logAll", text);
}

#endif
