/*
 * The four FMU state functions that work on a saved state alone, one implementation for
 * every fmurig binary (the FMUs' status shim, the loader of exported systems). Before
 * including this file, the binary defines STATE_GUID (its GUID), its fmi2GetFMUstate and
 * fmi2SetFMUstate, and
 *   static int state_allowed(fmi2Component c, const char *function);   its state machine
 *   static void state_refused(fmi2Component c, const char *function, const char *why);
 * `live_states`: the machine states a state may be taken in (fmi_states.h).
 */
#ifndef FMURIG_FMU_STATE_FUNCTIONS_H
#define FMURIG_FMU_STATE_FUNCTIONS_H

#include "fmi_states.h"
#include "fmu_state.h"

fmi2Status fmi2FreeFMUstate(fmi2Component c, fmi2FMUstate *s)
{
    if (!state_allowed(c, "fmi2FreeFMUstate"))
        return fmi2Error;
    if (!s || !*s)
        return fmi2OK;
    SavedState *state = saved_state_of(*s);
    if (!state) {
        state_refused(c, "fmi2FreeFMUstate", "the FMU state is not one this FMU made");
        return fmi2Error;
    }
    state->magic = 0;
    free(state->bytes);
    free(state);
    *s = NULL;
    return fmi2OK;
}

fmi2Status fmi2SerializedFMUstateSize(fmi2Component c, fmi2FMUstate s, size_t *size)
{
    if (!state_allowed(c, "fmi2SerializedFMUstateSize"))
        return fmi2Error;
    SavedState *state = saved_state_of(s);
    if (!state || !size) {
        state_refused(c, "fmi2SerializedFMUstateSize", "the FMU state is not one this FMU made");
        return fmi2Error;
    }
    *size = state_frame_size(STATE_GUID, state->size);
    return fmi2OK;
}

fmi2Status fmi2SerializeFMUstate(fmi2Component c, fmi2FMUstate s, fmi2Byte bytes[], size_t size)
{
    if (!state_allowed(c, "fmi2SerializeFMUstate"))
        return fmi2Error;
    SavedState *state = saved_state_of(s);
    char why[128];
    size_t needed = state ? state_frame_size(STATE_GUID, state->size) : 0;
    if (!state || !bytes || size < needed) {
        snprintf(why, sizeof why, state ? "the buffer holds %zu bytes, the state needs %zu"
                                        : "the FMU state is not one this FMU made", size, needed);
        state_refused(c, "fmi2SerializeFMUstate", why);
        return fmi2Error;
    }
    state_frame((unsigned char *)bytes, STATE_GUID, (unsigned)state->machine, state->time, state->bytes, state->size);
    return fmi2OK;
}

fmi2Status fmi2DeSerializeFMUstate(fmi2Component c, const fmi2Byte bytes[], size_t size, fmi2FMUstate *s)
{
    if (!state_allowed(c, "fmi2DeSerializeFMUstate"))
        return fmi2Error;
    unsigned machine;
    double time;
    const unsigned char *payload;
    size_t n;
    char why[256];
    if (!s) {
        state_refused(c, "fmi2DeSerializeFMUstate", "FMUstate is NULL");
        return fmi2Error;
    }
    if (!state_unframe((const unsigned char *)bytes, size, STATE_GUID, &machine, &time, &payload, &n, why,
                       sizeof why)) {
        state_refused(c, "fmi2DeSerializeFMUstate", why);
        return fmi2Error;
    }
    if (!(machine & LIVE_STATES) || (machine & (machine - 1)) || !isfinite(time)) {
        state_refused(c, "fmi2DeSerializeFMUstate", "the state's machine state or time is malformed");
        return fmi2Error;
    }
    unsigned char *copy = malloc(n ? n : 1);
    if (copy)
        memcpy(copy, payload, n);
    if (!copy || !saved_state_store(s, (int)machine, time, copy, n)) {
        state_refused(c, "fmi2DeSerializeFMUstate", "the FMU state given is not one this FMU made, or memory ran out");
        return fmi2Error;
    }
    return fmi2OK;
}

#endif
