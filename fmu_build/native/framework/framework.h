/* The interface between framework.c (every fmi2 function of an FMI 2.0 Co-Simulation FMU, shared by
 * both models) and one model's model.c, after the Modelica Reference FMUs' layout.
 *
 * The variables are the ones of the pythonfmu slave's table (fmu_build/slaves/<model>.py VARIABLES):
 * the build generates variables.h (VR_<name> = value reference, NUMBER_OF_VARIABLES, MODEL_IDENTIFIER,
 * MODEL_GUID) and variables.c (the table VARIABLES[], index = value reference) from it. Every value is
 * held as a double (Integer and Boolean values are exact in it); outputs are computed when read. */
#ifndef BALLSCREW_FRAMEWORK_H
#define BALLSCREW_FRAMEWORK_H

#include <stddef.h>

#include "fmi2Functions.h"
#include "core.h"

typedef enum { TYPE_REAL, TYPE_INTEGER, TYPE_BOOLEAN } VariableType;
typedef enum { CAUSALITY_PARAMETER, CAUSALITY_INPUT, CAUSALITY_OUTPUT } Causality;

typedef struct {
    const char *name;
    VariableType type;
    Causality causality;
    int tunable;      /* a parameter of variability "tunable": deferred to the next step while stepping */
    double start;
} Variable;

#include "variables.h"
#include "model.h"    /* MODEL_STATE_SIZE and ModelDerived of the model */

/* The phases of the pythonfmu slaves (fmu_build/slaves/slave.py ALLOWED). */
typedef enum { PHASE_INSTANTIATED, PHASE_INITIALIZATION, PHASE_STEPPING, PHASE_TERMINATED, PHASE_COUNT } Phase;

#define MESSAGE_SIZE 1024
#define REASON_SIZE 512   /* a reason that a message wraps */

/* Everything an FMU state holds: the phase, the time, the parameters and inputs, the tunables set since
 * the last step (in the order first set) and the model's state. */
typedef struct {
    Phase phase;
    double time;                            /* s */
    double values[NUMBER_OF_VARIABLES];     /* parameters and inputs (outputs: unused) */
    int n_pending;
    int pending_vr[NUMBER_OF_VARIABLES];
    double pending_value[NUMBER_OF_VARIABLES];
    double state[MODEL_STATE_SIZE];
} ModelData;

typedef struct FmuState FmuState;

typedef struct {
    ModelData d;
    ModelDerived derived;                  /* built from the parameters (the plant's constants, the profile) */
    unsigned long generation;              /* +1 at every fmi2Reset: older in-memory states are refused */
    FmuState *states;                      /* the in-memory FMU states this instance gave, not yet freed */
    char *name;
    fmi2CallbackFunctions functions;
    fmi2Boolean logging_on;
    char message[MESSAGE_SIZE];            /* scratch for a refusal's text (no allocation while stepping) */
} Instance;

/* ---- a model's functions (model.c); each returns 0 on success, else 1 with the message in why ---- */
/* The state and derived data of a new instance (the pythonfmu slave's constructor). */
void model_defaults(Instance *inst);
/* var.check of a parameter (0 if it has none). */
int model_check_parameter(int vr, double value, char *why, size_t n);
/* Derived data and the initial state from checked parameter values (exitInitializationMode and the
 * preview before it: _initialize). Writes only its outputs. */
int model_initialize(const Instance *inst, const double *values, double time, ModelDerived *derived,
                     double state[MODEL_STATE_SIZE], char *why, size_t n);
/* Derived data for the values with pending tunables applied (_tuned after the per-value checks). */
int model_tuned(const Instance *inst, const double *values, ModelDerived *derived, char *why, size_t n);
/* Advance over the step (1 with the message: refused, nothing changed; 2: a model error). */
int model_step(Instance *inst, double t, double h, char *why, size_t n);
/* The value of an output. */
double model_output(const Instance *inst, int vr);
/* A state being restored (_check_state): its model part checked and, when initialized, the derived data. */
int model_check_state(const Instance *inst, const ModelData *d, int initialized, ModelDerived *derived, char *why,
                      size_t n);

/* For models: log a message through the importer's logger (passed as an argument of "%s", so it may
 * hold any character). */
void log_message(Instance *inst, fmi2Status status, const char *category, const char *message);

#endif
