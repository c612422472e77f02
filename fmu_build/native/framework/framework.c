/* Every fmi2 function of the native FMUs (FMI 2.0 Co-Simulation), shared by the plant and the controller,
 * with the behaviour of the pythonfmu slaves (fmu_build/slaves/slave.py) call by call: the same phases
 * (ALLOWED below, as data), the same refusals and messages, with the statuses FMI 2.0 means: a call the
 * FMU refuses is fmi2Error (pythonfmu can only answer fmi2Fatal), a refused step fmi2Discard. A refused
 * call changes nothing: a set of several values is checked whole before any is applied, a step works on
 * copies. The FMU state is a copy of ModelData; serialized it is the versioned, bounded, checked format
 * of state_format.c. */
#include <math.h>
#include <stdint.h>
#include <stdio.h>
#include <string.h>

#include "framework.h"
#include "state_format.h"

/* What each phase accepts (slave.py ALLOWED): bit i of a call's mask is phase i. */
enum { CALL_SETUP, CALL_ENTER, CALL_EXIT, CALL_TERMINATE, CALL_DO_STEP, CALL_SET_PARAMETER, CALL_SET_TUNABLE,
       CALL_COUNT };
#define IN(phase) (1u << (phase))
static const unsigned ALLOWED[CALL_COUNT] = {
    [CALL_SETUP] = IN(PHASE_INSTANTIATED),
    [CALL_ENTER] = IN(PHASE_INSTANTIATED),
    [CALL_EXIT] = IN(PHASE_INITIALIZATION),
    [CALL_TERMINATE] = IN(PHASE_INSTANTIATED) | IN(PHASE_INITIALIZATION) | IN(PHASE_STEPPING) | IN(PHASE_TERMINATED),
    [CALL_DO_STEP] = IN(PHASE_STEPPING),
    [CALL_SET_PARAMETER] = IN(PHASE_INSTANTIATED) | IN(PHASE_INITIALIZATION),
    [CALL_SET_TUNABLE] = IN(PHASE_STEPPING),
};
/* The phase each life-cycle call leads to (slave.py TRANSITIONS). */
static const Phase TRANSITION[CALL_COUNT] = {
    [CALL_SETUP] = PHASE_INSTANTIATED, [CALL_ENTER] = PHASE_INITIALIZATION, [CALL_EXIT] = PHASE_STEPPING,
    [CALL_TERMINATE] = PHASE_TERMINATED,
};
static const char *const CALL_NAMES[CALL_COUNT] = {
    "fmi2SetupExperiment", "fmi2EnterInitializationMode", "fmi2ExitInitializationMode", "fmi2Terminate",
    "fmi2DoStep", "", ""};
static const char *const PHASE_NAMES[PHASE_COUNT] = {"instantiated", "initialization", "stepping", "terminated"};
static const char *const TYPE_NAMES[] = {"Real", "Integer", "Boolean"};
#define TIME_SLACK 1e-12     /* slave.py _TIME_SLACK: a communication point this close to the FMU's time passes */
#define STATE_MESSAGE_CHARS 300

static int initialized(Phase phase) { return phase == PHASE_STEPPING || phase == PHASE_TERMINATED; }

void log_message(Instance *inst, fmi2Status status, const char *category, const char *message) {
    if (status == fmi2OK && !inst->logging_on) return;
    inst->functions.logger(inst->functions.componentEnvironment, inst->name, status, category, "%s", message);
}

/* Log the refusal in inst->message and return status. The message is logged with status fmi2Error also
 * when the call returns fmi2Discard (a refused step), as the pythonfmu slaves log it. */
static fmi2Status refuse(Instance *inst, fmi2Status status) {
    log_message(inst, status == fmi2Discard ? fmi2Error : status, "logStatusError", inst->message);
    return status;
}

/* The value of a variable as Python's repr prints it (a Real, an int, or True/False). */
static const char *value_repr(const Variable *v, double value, char buffer[32]) {
    if (v->type == TYPE_BOOLEAN) return strcpy(buffer, value != 0.0 ? "True" : "False");
    if (v->type == TYPE_INTEGER) {
        snprintf(buffer, 32, "%ld", (long)value);
        return buffer;
    }
    return bs_repr(value, buffer);
}

/* ---- phases ---- */

static int require(Instance *inst, int call) {
    if (ALLOWED[call] & IN(inst->d.phase)) return 1;
    char accepting[128] = "";
    for (int p = 0; p < PHASE_COUNT; ++p) {
        if (!(ALLOWED[call] & IN(p))) continue;
        if (accepting[0]) strcat(accepting, " or ");
        strcat(accepting, PHASE_NAMES[p]);
    }
    snprintf(inst->message, MESSAGE_SIZE, "%s refused: the FMU is %s, and FMI 2.0 accepts it only when the FMU is %s%s",
             CALL_NAMES[call], PHASE_NAMES[inst->d.phase], accepting,
             (ALLOWED[call] & IN(PHASE_INSTANTIATED)) ? "; fmi2Reset starts over" : "");
    return 0;
}

/* Before initialization ends the outputs follow the parameters set so far (slave.py _preview): the model
 * is initialized from them if they are valid, and kept as it was if not. */
static int start(Instance *inst, ModelDerived *derived, double state[MODEL_STATE_SIZE], char *why) {
    for (int vr = 0; vr < NUMBER_OF_VARIABLES; ++vr)
        if (VARIABLES[vr].causality == CAUSALITY_PARAMETER &&
            model_check_parameter(vr, inst->d.values[vr], why, MESSAGE_SIZE))
            return 1;
    return model_initialize(inst, inst->d.values, inst->d.time, derived, state, why, MESSAGE_SIZE);
}

static void preview(Instance *inst) {
    ModelDerived derived;
    double state[MODEL_STATE_SIZE];
    char why[MESSAGE_SIZE];
    if (start(inst, &derived, state, why)) return;
    inst->derived = derived;
    memcpy(inst->d.state, state, sizeof state);
}

static void defaults(Instance *inst) {
    memset(&inst->d, 0, sizeof inst->d);
    inst->d.phase = PHASE_INSTANTIATED;
    for (int vr = 0; vr < NUMBER_OF_VARIABLES; ++vr) inst->d.values[vr] = VARIABLES[vr].start;
    model_defaults(inst);
}

/* ---- life cycle ---- */

fmi2Component fmi2Instantiate(fmi2String instanceName, fmi2Type fmuType, fmi2String fmuGUID,
                              fmi2String fmuResourceLocation, const fmi2CallbackFunctions *functions,
                              fmi2Boolean visible, fmi2Boolean loggingOn) {
    (void)fmuResourceLocation;
    (void)visible;
    if (functions == NULL || functions->logger == NULL || functions->allocateMemory == NULL ||
        functions->freeMemory == NULL || instanceName == NULL)
        return NULL;
    Instance *inst = functions->allocateMemory(1, sizeof(Instance));
    if (inst == NULL) return NULL;
    inst->functions = *functions;
    inst->logging_on = loggingOn;
    inst->name = functions->allocateMemory(strlen(instanceName) + 1, 1);
    if (inst->name == NULL) {
        functions->freeMemory(inst);
        return NULL;
    }
    strcpy(inst->name, instanceName);
    inst->states = NULL;
    inst->generation = 0;
    const char *problem = NULL;
    if (fmuType != fmi2CoSimulation) problem = "fmi2Instantiate refused: " MODEL_IDENTIFIER " is a Co-Simulation FMU only";
    else if (fmuGUID == NULL || strcmp(fmuGUID, MODEL_GUID) != 0)
        problem = "fmi2Instantiate refused: the GUID differs from the modelDescription's " MODEL_GUID;
    if (problem != NULL) {
        log_message(inst, fmi2Error, "logStatusError", problem);
        functions->freeMemory(inst->name);
        functions->freeMemory(inst);
        return NULL;
    }
    defaults(inst);
    return inst;
}

void fmi2FreeInstance(fmi2Component c) {
    Instance *inst = c;
    if (inst == NULL) return;
    fmi2CallbackFreeMemory free_memory = inst->functions.freeMemory;
    while (inst->states != NULL) {   /* states the host did not free die with the instance */
        FmuState *next = fmu_state_next(inst->states);
        free_memory(inst->states);
        inst->states = next;
    }
    free_memory(inst->name);
    free_memory(inst);
}

fmi2Status fmi2SetupExperiment(fmi2Component c, fmi2Boolean toleranceDefined, fmi2Real tolerance,
                               fmi2Real startTime, fmi2Boolean stopTimeDefined, fmi2Real stopTime) {
    Instance *inst = c;
    (void)toleranceDefined, (void)tolerance, (void)stopTimeDefined, (void)stopTime;
    if (inst == NULL) return fmi2Error;
    if (!require(inst, CALL_SETUP)) return refuse(inst, fmi2Error);
    inst->d.time = startTime;
    preview(inst);
    return fmi2OK;
}

static fmi2Status transition(Instance *inst, int call) {
    if (inst == NULL) return fmi2Error;
    if (!require(inst, call)) return refuse(inst, fmi2Error);
    inst->d.phase = TRANSITION[call];
    return fmi2OK;
}

fmi2Status fmi2EnterInitializationMode(fmi2Component c) { return transition(c, CALL_ENTER); }

fmi2Status fmi2ExitInitializationMode(fmi2Component c) {
    Instance *inst = c;
    if (inst == NULL) return fmi2Error;
    if (!require(inst, CALL_EXIT)) return refuse(inst, fmi2Error);
    ModelDerived derived;
    double state[MODEL_STATE_SIZE];
    if (start(inst, &derived, state, inst->message)) return refuse(inst, fmi2Error);   /* a refused parameter */
    inst->derived = derived;
    memcpy(inst->d.state, state, sizeof state);
    inst->d.phase = PHASE_STEPPING;
    return fmi2OK;
}

fmi2Status fmi2Terminate(fmi2Component c) { return transition(c, CALL_TERMINATE); }

fmi2Status fmi2Reset(fmi2Component c) {
    Instance *inst = c;
    if (inst == NULL) return fmi2Error;
    defaults(inst);
    inst->generation += 1;   /* as pythonfmu, whose reset makes a new slave: older states are another instance's */
    return fmi2OK;
}

const char *fmi2GetTypesPlatform(void) { return fmi2TypesPlatform; }

const char *fmi2GetVersion(void) { return fmi2Version; }

fmi2Status fmi2SetDebugLogging(fmi2Component c, fmi2Boolean loggingOn, size_t nCategories,
                               const fmi2String categories[]) {
    static const char *const known[] = {"logStatusWarning", "logStatusDiscard", "logStatusError", "logStatusFatal",
                                        "logAll"};
    Instance *inst = c;
    if (inst == NULL) return fmi2Error;
    for (size_t i = 0; i < nCategories; ++i) {
        int found = 0;
        for (size_t k = 0; k < sizeof known / sizeof known[0] && categories != NULL && categories[i] != NULL; ++k)
            found |= strcmp(categories[i], known[k]) == 0;
        if (!found) {
            snprintf(inst->message, MESSAGE_SIZE, "fmi2SetDebugLogging refused: category %zu is not one of "
                     "logStatusWarning, logStatusDiscard, logStatusError, logStatusFatal, logAll", i);
            return refuse(inst, fmi2Error);
        }
    }
    inst->logging_on = loggingOn;
    return fmi2OK;
}

/* ---- get and set ---- */

static const Variable *lookup(Instance *inst, fmi2ValueReference vr, VariableType type) {
    if (vr >= NUMBER_OF_VARIABLES) {
        snprintf(inst->message, MESSAGE_SIZE, "value reference %lu is unknown (%s has value references 0..%d)",
                 (unsigned long)vr, MODEL_IDENTIFIER, NUMBER_OF_VARIABLES - 1);
        return NULL;
    }
    const Variable *v = &VARIABLES[vr];
    if (v->type != type) {
        snprintf(inst->message, MESSAGE_SIZE, "value reference %lu (%s) is not of type %s", (unsigned long)vr,
                 v->name, TYPE_NAMES[type]);
        return NULL;
    }
    return v;
}

static int null_arguments(Instance *inst, const void *vr, const void *values, size_t nvr, const char *function) {
    if (nvr == 0 || (vr != NULL && values != NULL)) return 0;
    snprintf(inst->message, MESSAGE_SIZE, "%s refused: vr[] or value[] is NULL", function);
    return 1;
}

static fmi2Status get_values(Instance *inst, const fmi2ValueReference vr[], size_t nvr, VariableType type,
                             double out[], const char *function) {
    if (inst == NULL) return fmi2Error;
    if (null_arguments(inst, vr, out, nvr, function)) return refuse(inst, fmi2Error);
    for (size_t i = 0; i < nvr; ++i) {
        const Variable *v = lookup(inst, vr[i], type);
        if (v == NULL) return refuse(inst, fmi2Error);
        out[i] = v->causality == CAUSALITY_OUTPUT ? model_output(inst, (int)vr[i]) : inst->d.values[vr[i]];
    }
    return fmi2OK;
}

/* Values are converted in chunks through a small buffer (no allocation). */
#define CHUNK 64

fmi2Status fmi2GetReal(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, fmi2Real value[]) {
    return get_values(c, vr, nvr, TYPE_REAL, value, "fmi2GetReal");
}

fmi2Status fmi2GetInteger(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, fmi2Integer value[]) {
    double buffer[CHUNK];
    for (size_t i = 0; i < nvr; i += CHUNK) {
        size_t n = nvr - i < CHUNK ? nvr - i : CHUNK;
        fmi2Status status = get_values(c, vr ? vr + i : NULL, n, TYPE_INTEGER, value ? buffer : NULL, "fmi2GetInteger");
        if (status != fmi2OK) return status;
        for (size_t k = 0; k < n; ++k) value[i + k] = (fmi2Integer)buffer[k];
    }
    return c == NULL ? fmi2Error : fmi2OK;
}

fmi2Status fmi2GetBoolean(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, fmi2Boolean value[]) {
    double buffer[CHUNK];
    for (size_t i = 0; i < nvr; i += CHUNK) {
        size_t n = nvr - i < CHUNK ? nvr - i : CHUNK;
        fmi2Status status = get_values(c, vr ? vr + i : NULL, n, TYPE_BOOLEAN, value ? buffer : NULL, "fmi2GetBoolean");
        if (status != fmi2OK) return status;
        for (size_t k = 0; k < n; ++k) value[i + k] = buffer[k] != 0.0 ? fmi2True : fmi2False;
    }
    return c == NULL ? fmi2Error : fmi2OK;
}

static int is_pending(const Instance *inst, int vr) {
    for (int i = 0; i < inst->d.n_pending; ++i)
        if (inst->d.pending_vr[i] == vr) return i;
    return -1;
}

/* All values checked before any is applied (slave.py _set, which applies them one by one). */
static fmi2Status set_values(Instance *inst, const fmi2ValueReference vr[], size_t nvr, VariableType type,
                             const double values[], const char *function) {
    if (inst == NULL) return fmi2Error;
    if (null_arguments(inst, vr, values, nvr, function)) return refuse(inst, fmi2Error);
    int parameters = 0;
    for (size_t i = 0; i < nvr; ++i)
        if (lookup(inst, vr[i], type) == NULL) return refuse(inst, fmi2Error);
    for (size_t i = 0; i < nvr; ++i) {
        const Variable *v = &VARIABLES[vr[i]];
        if (v->causality == CAUSALITY_OUTPUT) {
            snprintf(inst->message, MESSAGE_SIZE, "value reference %lu (%s) cannot be set: its causality is output",
                     (unsigned long)vr[i], v->name);
            return refuse(inst, fmi2Error);
        }
    }
    for (size_t i = 0; i < nvr; ++i) {
        const Variable *v = &VARIABLES[vr[i]];
        char r[32];
        if (v->causality != CAUSALITY_PARAMETER || (ALLOWED[CALL_SET_PARAMETER] & IN(inst->d.phase))) continue;
        if (!(ALLOWED[CALL_SET_TUNABLE] & IN(inst->d.phase))) {
            snprintf(inst->message, MESSAGE_SIZE, "%s cannot be set: the FMU is %s (attempted value %s)", v->name,
                     PHASE_NAMES[inst->d.phase], value_repr(v, values[i], r));
            return refuse(inst, fmi2Error);
        }
        if (!v->tunable) {
            snprintf(inst->message, MESSAGE_SIZE, "%s is a fixed parameter and cannot be set after initialization "
                     "(attempted value %s)", v->name, value_repr(v, values[i], r));
            return refuse(inst, fmi2Error);
        }
    }
    for (size_t i = 0; i < nvr; ++i) {
        int index = (int)vr[i];
        if (VARIABLES[index].causality == CAUSALITY_PARAMETER && (ALLOWED[CALL_SET_TUNABLE] & IN(inst->d.phase))) {
            int k = is_pending(inst, index);   /* deferred to the next step, in the order first set */
            if (k < 0) {
                k = inst->d.n_pending++;
                inst->d.pending_vr[k] = index;
            }
            inst->d.pending_value[k] = values[i];
            continue;
        }
        inst->d.values[index] = values[i];
        parameters |= VARIABLES[index].causality == CAUSALITY_PARAMETER;
    }
    if (parameters) preview(inst);
    return fmi2OK;
}

fmi2Status fmi2SetReal(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, const fmi2Real value[]) {
    return set_values(c, vr, nvr, TYPE_REAL, value, "fmi2SetReal");
}

/* Integer and Boolean values are converted to doubles in one buffer of the instance's size: a list longer
 * than the variables must repeat one, which is then set twice; beyond NUMBER_OF_VARIABLES*4 it is refused. */
#define MAX_SET (NUMBER_OF_VARIABLES * 4)

fmi2Status fmi2SetInteger(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, const fmi2Integer value[]) {
    Instance *inst = c;
    double buffer[MAX_SET];
    if (inst == NULL) return fmi2Error;
    if (null_arguments(inst, vr, value, nvr, "fmi2SetInteger")) return refuse(inst, fmi2Error);
    if (nvr > MAX_SET) {
        snprintf(inst->message, MESSAGE_SIZE, "fmi2SetInteger refused: %zu values (at most %d)", nvr, MAX_SET);
        return refuse(inst, fmi2Error);
    }
    for (size_t i = 0; i < nvr; ++i) buffer[i] = value[i];
    return set_values(inst, vr, nvr, TYPE_INTEGER, buffer, "fmi2SetInteger");
}

fmi2Status fmi2SetBoolean(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, const fmi2Boolean value[]) {
    Instance *inst = c;
    double buffer[MAX_SET];
    if (inst == NULL) return fmi2Error;
    if (null_arguments(inst, vr, value, nvr, "fmi2SetBoolean")) return refuse(inst, fmi2Error);
    if (nvr > MAX_SET) {
        snprintf(inst->message, MESSAGE_SIZE, "fmi2SetBoolean refused: %zu values (at most %d)", nvr, MAX_SET);
        return refuse(inst, fmi2Error);
    }
    for (size_t i = 0; i < nvr; ++i) buffer[i] = value[i] ? 1.0 : 0.0;
    return set_values(inst, vr, nvr, TYPE_BOOLEAN, buffer, "fmi2SetBoolean");
}

static fmi2Status no_strings(fmi2Component c, const fmi2ValueReference vr[], size_t nvr) {
    Instance *inst = c;
    if (inst == NULL) return fmi2Error;
    if (nvr == 0) return fmi2OK;
    snprintf(inst->message, MESSAGE_SIZE, "value references [%lu%s]: %s has no String variables",
             vr ? (unsigned long)vr[0] : 0UL, nvr > 1 ? ", ..." : "", MODEL_IDENTIFIER);
    return refuse(inst, fmi2Error);
}

fmi2Status fmi2GetString(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, fmi2String value[]) {
    (void)value;
    return no_strings(c, vr, nvr);
}

fmi2Status fmi2SetString(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, const fmi2String value[]) {
    (void)value;
    return no_strings(c, vr, nvr);
}

/* ---- stepping ---- */

static fmi2Status tuned_step(Instance *inst, double t, double h) {
    char r[32];
    ModelData kept = inst->d;
    ModelDerived kept_derived = inst->derived;
    double values[NUMBER_OF_VARIABLES];
    int n = inst->d.n_pending;
    inst->d.n_pending = 0;   /* the pending values are used (applied or rejected) by this step */
    memcpy(values, inst->d.values, sizeof values);
    for (int i = 0; i < n; ++i) values[inst->d.pending_vr[i]] = inst->d.pending_value[i];
    char why[REASON_SIZE];
    ModelDerived derived;
    int bad = 0;
    for (int i = 0; i < n && !bad; ++i)
        bad = model_check_parameter(inst->d.pending_vr[i], inst->d.pending_value[i], why, sizeof why);
    if (!bad) bad = model_tuned(inst, values, &derived, why, sizeof why);
    if (bad) {
        snprintf(inst->message, MESSAGE_SIZE, "parameter %s; the new value is rejected, the step refused and the "
                 "previous parameter values are kept", why);
        return refuse(inst, fmi2Discard);
    }
    memcpy(inst->d.values, values, sizeof values);
    inst->derived = derived;
    int result = model_step(inst, t, h, inst->message, MESSAGE_SIZE);
    if (result == 0) {
        inst->d.time = t + h;
        return fmi2OK;
    }
    fmi2Status status = refuse(inst, result == 1 ? fmi2Discard : fmi2Error);
    int length = snprintf(inst->message, MESSAGE_SIZE, "the parameter values set since the last step (");
    for (int i = 0; i < n && length < MESSAGE_SIZE; ++i)
        length += snprintf(inst->message + length, (size_t)(MESSAGE_SIZE - length), "%s%s = %s", i ? ", " : "",
                           VARIABLES[kept.pending_vr[i]].name,
                           value_repr(&VARIABLES[kept.pending_vr[i]], kept.pending_value[i], r));
    if (length < MESSAGE_SIZE)
        snprintf(inst->message + length, (size_t)(MESSAGE_SIZE - length), ") are rejected and the previous ones kept");
    kept.n_pending = 0;
    inst->d = kept;
    inst->derived = kept_derived;
    refuse(inst, status);
    return status;
}

fmi2Status fmi2DoStep(fmi2Component c, fmi2Real currentCommunicationPoint, fmi2Real communicationStepSize,
                      fmi2Boolean noSetFMUStatePriorToCurrentPoint) {
    Instance *inst = c;
    double t = currentCommunicationPoint, h = communicationStepSize;
    char rt[32], rh[32], rv[32];
    (void)noSetFMUStatePriorToCurrentPoint;
    if (inst == NULL) return fmi2Error;
    if (inst->d.phase != PHASE_STEPPING) {
        snprintf(inst->message, MESSAGE_SIZE, "doStep at t = %s refused: the FMU is %s%s", bs_repr(t, rt),
                 PHASE_NAMES[inst->d.phase],
                 initialized(inst->d.phase) ? "" : ", not initialized (call exitInitializationMode first)");
        return refuse(inst, fmi2Discard);
    }
    if (!(0.0 < h && h < INFINITY)) {
        snprintf(inst->message, MESSAGE_SIZE, "step size = %s at t = %s refused (must be a finite number > 0)",
                 bs_repr(h, rh), bs_repr(t, rt));
        return refuse(inst, fmi2Discard);
    }
    if (!(fabs(t - inst->d.time) <= TIME_SLACK * fabs(inst->d.time))) {
        snprintf(inst->message, MESSAGE_SIZE, "doStep at t = %s refused: the communication point must be the FMU's "
                 "time %s, the end of the previous step (FMI 2.0), to within %g of it (restore an FMU state to go "
                 "back or forward)", bs_repr(t, rt), bs_repr(inst->d.time, rv), TIME_SLACK);
        return refuse(inst, fmi2Discard);
    }
    const char *bad = NULL;   /* the first non-finite input by name, as slave.py's min() */
    int bad_vr = -1;
    for (int vr = 0; vr < NUMBER_OF_VARIABLES; ++vr)
        if (VARIABLES[vr].causality == CAUSALITY_INPUT && !isfinite(inst->d.values[vr]) &&
            (bad == NULL || strcmp(VARIABLES[vr].name, bad) < 0)) {
            bad = VARIABLES[vr].name;
            bad_vr = vr;
        }
    if (bad != NULL) {
        snprintf(inst->message, MESSAGE_SIZE, "input %s = %s is not finite (must be a finite number) at t = %s: "
                 "step refused", bad, bs_repr(inst->d.values[bad_vr], rv), bs_repr(t, rt));
        return refuse(inst, fmi2Discard);
    }
    if (inst->d.n_pending > 0) return tuned_step(inst, t, h);
    int result = model_step(inst, t, h, inst->message, MESSAGE_SIZE);
    if (result == 0) {
        inst->d.time = t + h;
        return fmi2OK;
    }
    return refuse(inst, result == 1 ? fmi2Discard : fmi2Error);
}

fmi2Status fmi2CancelStep(fmi2Component c) {
    Instance *inst = c;
    if (inst == NULL) return fmi2Error;
    snprintf(inst->message, MESSAGE_SIZE, "fmi2CancelStep refused: the steps are not asynchronous");
    return refuse(inst, fmi2Error);
}

/* ---- status ---- */

static fmi2Status no_status(Instance *inst, const char *function, int kind) {
    if (inst == NULL) return fmi2Error;
    snprintf(inst->message, MESSAGE_SIZE, "%s: status kind %d is not provided", function, kind);
    return refuse(inst, fmi2Discard);
}

fmi2Status fmi2GetStatus(fmi2Component c, const fmi2StatusKind s, fmi2Status *value) {
    (void)value;
    return no_status(c, "fmi2GetStatus", s);
}

fmi2Status fmi2GetRealStatus(fmi2Component c, const fmi2StatusKind s, fmi2Real *value) {
    Instance *inst = c;
    if (inst == NULL || value == NULL || s != fmi2LastSuccessfulTime) return no_status(inst, "fmi2GetRealStatus", s);
    *value = inst->d.time;
    return fmi2OK;
}

fmi2Status fmi2GetIntegerStatus(fmi2Component c, const fmi2StatusKind s, fmi2Integer *value) {
    (void)value;
    return no_status(c, "fmi2GetIntegerStatus", s);
}

fmi2Status fmi2GetBooleanStatus(fmi2Component c, const fmi2StatusKind s, fmi2Boolean *value) {
    Instance *inst = c;
    if (inst == NULL || value == NULL || s != fmi2Terminated) return no_status(inst, "fmi2GetBooleanStatus", s);
    *value = fmi2False;   /* the models never ask to end the simulation */
    return fmi2OK;
}

fmi2Status fmi2GetStringStatus(fmi2Component c, const fmi2StatusKind s, fmi2String *value) {
    (void)value;
    return no_status(c, "fmi2GetStringStatus", s);
}

/* ---- not provided (the modelDescription says so) ---- */

static fmi2Status not_provided(fmi2Component c, const char *function) {
    Instance *inst = c;
    if (inst == NULL) return fmi2Error;
    snprintf(inst->message, MESSAGE_SIZE, "%s refused: not provided by %s", function, MODEL_IDENTIFIER);
    return refuse(inst, fmi2Error);
}

fmi2Status fmi2GetDirectionalDerivative(fmi2Component c, const fmi2ValueReference vUnknown_ref[], size_t nUnknown,
                                        const fmi2ValueReference vKnown_ref[], size_t nKnown,
                                        const fmi2Real dvKnown[], fmi2Real dvUnknown[]) {
    (void)vUnknown_ref, (void)nUnknown, (void)vKnown_ref, (void)nKnown, (void)dvKnown, (void)dvUnknown;
    return not_provided(c, "fmi2GetDirectionalDerivative");
}

fmi2Status fmi2SetRealInputDerivatives(fmi2Component c, const fmi2ValueReference vr[], size_t nvr,
                                       const fmi2Integer order[], const fmi2Real value[]) {
    (void)vr, (void)nvr, (void)order, (void)value;
    return not_provided(c, "fmi2SetRealInputDerivatives");
}

fmi2Status fmi2GetRealOutputDerivatives(fmi2Component c, const fmi2ValueReference vr[], size_t nvr,
                                        const fmi2Integer order[], fmi2Real value[]) {
    (void)vr, (void)nvr, (void)order, (void)value;
    return not_provided(c, "fmi2GetRealOutputDerivatives");
}

/* ---- FMU state (slave.py _get_fmu_state / _set_fmu_state) ---- */

fmi2Status fmi2GetFMUstate(fmi2Component c, fmi2FMUstate *FMUstate) {
    Instance *inst = c;
    if (inst == NULL) return fmi2Error;
    if (FMUstate == NULL) {
        snprintf(inst->message, MESSAGE_SIZE, "fmi2GetFMUstate refused: FMUstate is NULL");
        return refuse(inst, fmi2Error);
    }
    FmuState *state = fmu_state_owned(inst, *FMUstate);   /* FMI 2.0: a given state is overwritten in place */
    if (*FMUstate != NULL && state == NULL) {
        snprintf(inst->message, MESSAGE_SIZE, "fmi2GetFMUstate refused: *FMUstate is not a state of this instance");
        return refuse(inst, fmi2Error);
    }
    if (state == NULL && (state = fmu_state_new(inst)) == NULL) {
        snprintf(inst->message, MESSAGE_SIZE, "fmi2GetFMUstate refused: out of memory");
        return refuse(inst, fmi2Error);
    }
    fmu_state_store(state, inst, &inst->d);
    *FMUstate = state;
    return fmi2OK;
}

/* The checks of slave.py _checked_state on d: 0, or 1 with the reason in why; touches nothing. */
static int checked_state(const Instance *inst, const ModelData *d, ModelDerived *derived, char *why, size_t n) {
    char r[32];
    if (!(d->phase >= 0 && d->phase < PHASE_COUNT)) {
        snprintf(why, n, "_phase = %d is not one of ('instantiated', 'initialization', 'stepping', 'terminated')",
                 (int)d->phase);
        return 1;
    }
    int init = initialized(d->phase);
    if (!isfinite(d->time)) {
        snprintf(why, n, "_time = %s is not a finite number", bs_repr(d->time, r));
        return 1;
    }
    for (int vr = 0; vr < NUMBER_OF_VARIABLES; ++vr) {
        const Variable *v = &VARIABLES[vr];
        double x = d->values[vr];
        if (v->causality == CAUSALITY_OUTPUT) continue;
        if ((v->type == TYPE_INTEGER && !(x == floor(x) && fabs(x) <= 2147483647.0)) ||
            (v->type == TYPE_BOOLEAN && !(x == 0.0 || x == 1.0))) {
            snprintf(why, n, "%s = %s is not a%s %s", v->name, bs_repr(x, r), v->type == TYPE_INTEGER ? "n" : "",
                     TYPE_NAMES[v->type]);
            return 1;
        }
        if (init && v->causality == CAUSALITY_PARAMETER && model_check_parameter(vr, x, why, n)) return 1;
    }
    if (d->n_pending > 0 && !init) {
        snprintf(why, n, "_pending holds %d values in phase %s: parameters are deferred only after initialization",
                 d->n_pending, PHASE_NAMES[d->phase]);
        return 1;
    }
    for (int i = 0; i < d->n_pending; ++i) {
        int vr = d->pending_vr[i];
        if (vr < 0 || vr >= NUMBER_OF_VARIABLES || VARIABLES[vr].causality != CAUSALITY_PARAMETER) {
            snprintf(why, n, "_pending sets value reference %d, which is not a parameter of %s", vr, MODEL_IDENTIFIER);
            return 1;
        }
        if (!VARIABLES[vr].tunable) {
            snprintf(why, n, "_pending sets %s = %s, but %s is a fixed parameter and cannot be set after "
                     "initialization", VARIABLES[vr].name, value_repr(&VARIABLES[vr], d->pending_value[i], r),
                     VARIABLES[vr].name);
            return 1;
        }
        for (int k = 0; k < i; ++k)
            if (d->pending_vr[k] == vr) {
                snprintf(why, n, "_pending sets %s twice", VARIABLES[vr].name);
                return 1;
            }
    }
    return model_check_state(inst, d, init, derived, why, n);
}

fmi2Status fmi2SetFMUstate(fmi2Component c, fmi2FMUstate FMUstate) {
    Instance *inst = c;
    if (inst == NULL) return fmi2Error;
    char why[MESSAGE_SIZE];
    ModelData d;
    ModelDerived derived = inst->derived;
    FmuState *state = fmu_state_owned(inst, FMUstate);   /* never dereferences a state that is not ours */
    if (state == NULL) {
        snprintf(why, sizeof why, FMUstate == NULL ? "FMUstate is NULL" : "it was taken from another instance "
                 "(serialize and deserialize it to move a state between instances)");
    } else if (!fmu_state_load(state, inst, &d)) {
        snprintf(why, sizeof why, "it was taken from this instance before fmi2Reset (serialize and deserialize it "
                 "to keep it)");
    } else if (!checked_state(inst, &d, &derived, why, sizeof why)) {
        inst->d = d;
        inst->derived = derived;
        if (!initialized(d.phase)) preview(inst);   /* the outputs follow the restored parameters */
        return fmi2OK;
    }
    snprintf(inst->message, MESSAGE_SIZE, "FMU state refused: %.*s%s", STATE_MESSAGE_CHARS, why,
             strlen(why) > STATE_MESSAGE_CHARS ? " ..." : "");
    return refuse(inst, fmi2Error);
}

fmi2Status fmi2FreeFMUstate(fmi2Component c, fmi2FMUstate *FMUstate) {
    Instance *inst = c;
    if (inst == NULL) return fmi2Error;
    if (FMUstate == NULL || *FMUstate == NULL) return fmi2OK;
    if (!fmu_state_free(inst, *FMUstate)) {
        snprintf(inst->message, MESSAGE_SIZE, "fmi2FreeFMUstate refused: not a state of this instance");
        return refuse(inst, fmi2Error);
    }
    *FMUstate = NULL;
    return fmi2OK;
}

fmi2Status fmi2SerializedFMUstateSize(fmi2Component c, fmi2FMUstate FMUstate, size_t *size) {
    Instance *inst = c;
    if (inst == NULL) return fmi2Error;
    if (fmu_state_owned(inst, FMUstate) == NULL || size == NULL) {
        snprintf(inst->message, MESSAGE_SIZE, "fmi2SerializedFMUstateSize refused: not a state of this instance, "
                 "or size is NULL");
        return refuse(inst, fmi2Error);
    }
    *size = SERIALIZED_SIZE;
    return fmi2OK;
}

fmi2Status fmi2SerializeFMUstate(fmi2Component c, fmi2FMUstate FMUstate, fmi2Byte serializedState[], size_t size) {
    Instance *inst = c;
    if (inst == NULL) return fmi2Error;
    FmuState *state = fmu_state_owned(inst, FMUstate);
    if (state == NULL || serializedState == NULL || size < SERIALIZED_SIZE) {
        snprintf(inst->message, MESSAGE_SIZE, "fmi2SerializeFMUstate refused: not a state of this instance, or a "
                 "buffer of %zu bytes (needs %d)", serializedState == NULL ? (size_t)0 : size, SERIALIZED_SIZE);
        return refuse(inst, fmi2Error);
    }
    serialize_state(state, (unsigned char *)serializedState);
    return fmi2OK;
}

fmi2Status fmi2DeSerializeFMUstate(fmi2Component c, const fmi2Byte serializedState[], size_t size,
                                   fmi2FMUstate *FMUstate) {
    Instance *inst = c;
    if (inst == NULL) return fmi2Error;
    ModelData d;
    char why[REASON_SIZE];
    if (FMUstate == NULL || serializedState == NULL) {
        snprintf(inst->message, MESSAGE_SIZE, "FMU state refused: serializedState or FMUstate is NULL");
        return refuse(inst, fmi2Error);
    }
    if (!deserialize_state((const unsigned char *)serializedState, size, &d, why, sizeof why)) {
        snprintf(inst->message, MESSAGE_SIZE, "FMU state refused: not a valid serialized state (%s)", why);
        return refuse(inst, fmi2Error);
    }
    FmuState *state = fmu_state_owned(inst, *FMUstate);
    if (*FMUstate != NULL && state == NULL) {
        snprintf(inst->message, MESSAGE_SIZE, "fmi2DeSerializeFMUstate refused: *FMUstate is not a state of this "
                 "instance");
        return refuse(inst, fmi2Error);
    }
    if (state == NULL && (state = fmu_state_new(inst)) == NULL) {
        snprintf(inst->message, MESSAGE_SIZE, "fmi2DeSerializeFMUstate refused: out of memory");
        return refuse(inst, fmi2Error);
    }
    fmu_state_store(state, NULL, &d);   /* no owner: any instance of the model may restore it */
    *FMUstate = state;
    return fmi2OK;
}
