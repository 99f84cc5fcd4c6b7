/*
 * The FMI 2.0 co-simulation state machine (FMI 2.0.4 §4.2.4, the table of the calls
 * allowed in each state), shared by the FMUs' status shim and the loader of exported
 * systems: one mask of the states each function may be called in.
 *
 * A call outside its mask answers fmi2Error, is logged with the function and the state,
 * and changes nothing. A call that answers fmi2Error moves the instance to `error`,
 * fmi2Fatal to `fatal`; in `error` only the getters (for diagnosis), the FMU state
 * functions but fmi2GetFMUstate, fmi2Reset, fmi2SetDebugLogging and fmi2FreeInstance are
 * allowed; in `fatal` only fmi2FreeInstance. fmi2DoStep runs synchronously here, so
 * there is no `step in progress` state and fmi2CancelStep is never allowed.
 */
#ifndef FMURIG_FMI_STATES_H
#define FMURIG_FMI_STATES_H

enum {
    INSTANTIATED = 1 << 0,
    INITIALIZATION_MODE = 1 << 1,
    STEP_COMPLETE = 1 << 2,
    STEP_FAILED = 1 << 3,
    TERMINATED = 1 << 4,
    ERROR_STATE = 1 << 5,
    FATAL_STATE = 1 << 6,
};

#define LIVE_STATES (INSTANTIATED | INITIALIZATION_MODE | STEP_COMPLETE | STEP_FAILED | TERMINATED)
#define MASK_fmi2SetDebugLogging (LIVE_STATES | ERROR_STATE)
#define MASK_fmi2SetupExperiment INSTANTIATED
#define MASK_fmi2EnterInitializationMode INSTANTIATED
#define MASK_fmi2ExitInitializationMode INITIALIZATION_MODE
#define MASK_fmi2Terminate (STEP_COMPLETE | STEP_FAILED)
#define MASK_fmi2Reset (LIVE_STATES | ERROR_STATE)
#define MASK_fmi2GetValues (INITIALIZATION_MODE | STEP_COMPLETE | STEP_FAILED | TERMINATED | ERROR_STATE)
#define MASK_fmi2SetValues (INSTANTIATED | INITIALIZATION_MODE | STEP_COMPLETE)
#define MASK_fmi2GetFMUstate LIVE_STATES
#define MASK_fmi2UseFMUstate (LIVE_STATES | ERROR_STATE)   /* set, free, (de)serialize */
#define MASK_fmi2GetDirectionalDerivative MASK_fmi2GetValues
#define MASK_fmi2SetRealInputDerivatives (INSTANTIATED | INITIALIZATION_MODE | STEP_COMPLETE)
#define MASK_fmi2GetRealOutputDerivatives (STEP_COMPLETE | STEP_FAILED | TERMINATED | ERROR_STATE)
#define MASK_fmi2DoStep STEP_COMPLETE
#define MASK_fmi2CancelStep 0
#define MASK_fmi2GetStatus (STEP_COMPLETE | STEP_FAILED | TERMINATED)

static inline const char *fmi_state_name(int state)
{
    switch (state) {
    case INSTANTIATED: return "instantiated";
    case INITIALIZATION_MODE: return "initialization mode";
    case STEP_COMPLETE: return "step complete";
    case STEP_FAILED: return "step failed";
    case TERMINATED: return "terminated";
    case ERROR_STATE: return "error";
    case FATAL_STATE: return "fatal";
    default: return "unknown";
    }
}

/* The state after a call that answered `status`. */
static inline int fmi_state_after(int state, int status)
{
    return status == 3 /* fmi2Error */ ? ERROR_STATE : status == 4 /* fmi2Fatal */ ? FATAL_STATE : state;
}

/* |t − own| within a relative 1e-12 of the larger of the FMU's time and the step. */
static inline int fmi_same_time(double t, double own, double h)
{
    double scale = (own < 0 ? -own : own) > h ? (own < 0 ? -own : own) : h;
    double d = t - own;
    return d == d && (d < 0 ? -d : d) <= 1e-12 * scale;
}

#endif
