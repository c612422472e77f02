/* The interface between framework.c (every fmi2 function of an FMI 2.0 Co-Simulation FMU) and one
 * model's model.c (its start, output and step functions).
 *
 * A model's variables are the ScalarVariables of its modelDescription.xml: build.py generates
 * variables.h (VR_<name> = the value reference, NUMBER_OF_VARIABLES, MODEL_GUID) and variables.c
 * (the table VARIABLES[], index = value reference) from it, so the XML is the only list. */
#ifndef CONFORMANCE_FRAMEWORK_H
#define CONFORMANCE_FRAMEWORK_H

#include "fmi2Functions.h"

#define STRING_CAPACITY 64   /* bytes of a String variable's value, the terminating NUL included */
#define INTERNAL_SLOTS 4     /* model-private Real states that are no variable (next event time, ...) */

typedef enum { TYPE_REAL, TYPE_INTEGER, TYPE_BOOLEAN, TYPE_STRING, TYPE_ENUMERATION } VariableType;
typedef enum { CAUSALITY_PARAMETER, CAUSALITY_INPUT, CAUSALITY_OUTPUT } Causality;

typedef union {
    fmi2Real real;
    fmi2Integer integer;   /* Integer and Enumeration */
    fmi2Boolean boolean;
    char string[STRING_CAPACITY];
} Value;

typedef struct {
    const char *name;
    VariableType type;
    Causality causality;
    int tunable;                 /* parameter with variability="tunable": settable while stepping */
    fmi2Integer min, max;        /* Enumeration: the range of its items' values */
    Value start;
} Variable;

#include "variables.h"

/* The life-cycle phases of FMI 2.0 CS (section 4.3.1), as bits so that a call's allowed set is a mask. */
typedef enum {
    PHASE_INSTANTIATED = 1, PHASE_INITIALIZATION = 2, PHASE_STEP_COMPLETE = 4,
    PHASE_STEP_FAILED = 8, PHASE_TERMINATED = 16, PHASE_ERROR = 32
} Phase;

/* Everything that changes while the FMU runs: an FMU state is a copy of it. */
typedef struct {
    unsigned long magic;         /* STATE_MAGIC ^ the model's GUID hash: refuses another model's state */
    Phase phase;
    fmi2Real time;               /* s */
    fmi2Boolean stop_time_defined;
    fmi2Real stop_time;          /* s */
    fmi2Boolean terminated;      /* the model asked to end the simulation (fmi2Terminated) */
    fmi2Real internal[INTERNAL_SLOTS];
    fmi2Status read_status;      /* set by a model: what every get call answers (fmi2OK; fmi2Warning or fmi2Discard logged) */
    fmi2Status write_status;     /* set by a model: what every set call answers (fmi2OK; fmi2Warning or fmi2Discard logged) */
    fmi2Boolean no_set_prior;    /* the last fmi2DoStep's noSetFMUStatePriorToCurrentPoint */
    Value values[NUMBER_OF_VARIABLES];
} ModelData;

typedef struct {
    ModelData d;
    char *name;
    fmi2CallbackFunctions functions;
    fmi2Boolean logging_on;
} Instance;

typedef enum { STEP_OK, STEP_WARNING, STEP_TERMINATE, STEP_DISCARD, STEP_REFUSED, STEP_ERROR } StepResult;

/* A model's functions (model.c). */
void model_start(Instance *inst);       /* states from the parameters at d.time (before and in initialization) */
void model_outputs(Instance *inst);     /* outputs from the inputs and states (after every set, step, start) */
/* Advance from d.time to t_end; on STEP_TERMINATE (asks to end the simulation), STEP_DISCARD (cannot
 * go on, without asking to end it) and STEP_REFUSED (refuses the step as pythonfmu does: fmi2Discard with
 * fmi2Terminated true after an error) set d.time to the time reached; on STEP_WARNING (completed, but
 * fmi2Warning), STEP_REFUSED and STEP_ERROR log why. */
StepResult model_step(Instance *inst, fmi2Real t_end);

/* For models: log a message (a status other than fmi2OK always, fmi2OK if logging is on). The text is
 * passed as the logger's message (a format to C loggers): it must contain no '%' of its own. */
void log_message(Instance *inst, fmi2Status status, const char *category, const char *format, ...);

/* Time events: an event at t_event belongs to the step ending at t_end if it is not after t_end by
 * more than the rounding of t0 + k*h (relative 1e-9). */
int event_due(fmi2Real t_event, fmi2Real t_end);

#define R(name) (inst->d.values[VR_##name].real)
#define I(name) (inst->d.values[VR_##name].integer)
#define B(name) (inst->d.values[VR_##name].boolean)
#define S(name) (inst->d.values[VR_##name].string)

#endif
