/* Every fmi2 function of a conformance-test FMU (FMI 2.0 Co-Simulation), shared by all models in
 * the manner of the Modelica Reference FMUs' fmi2Functions.c: a call outside the phases where FMI 2.0
 * allows it, an unknown value reference, a value of the wrong type, a variable that may not be set now,
 * or a bad argument is refused with fmi2Error and a logged message naming the call, the variable or
 * value and the limit (logged whether or not logging is on); a refused call changes nothing (the instance stays usable). A model error in
 * fmi2DoStep puts the instance in the error phase. */
#include <math.h>
#include <stdarg.h>
#include <stdio.h>
#include <string.h>

#include "framework.h"

#define STATE_MAGIC 0x436f6e66UL

#define ALL_PHASES (PHASE_INSTANTIATED | PHASE_INITIALIZATION | PHASE_STEP_COMPLETE | \
                    PHASE_STEP_FAILED | PHASE_TERMINATED | PHASE_ERROR)
#define BEFORE_RUN (PHASE_INSTANTIATED | PHASE_INITIALIZATION)
#define READABLE (PHASE_INITIALIZATION | PHASE_STEP_COMPLETE | PHASE_STEP_FAILED | PHASE_TERMINATED | PHASE_ERROR)
#define INPUT_SETTABLE (PHASE_INSTANTIATED | PHASE_INITIALIZATION | PHASE_STEP_COMPLETE)
#define STATUS_PHASES (PHASE_STEP_COMPLETE | PHASE_STEP_FAILED | PHASE_TERMINATED)
#define STATE_PHASES (ALL_PHASES & ~PHASE_ERROR)

static const char *const TYPE_NAMES[] = {"Real", "Integer", "Boolean", "String", "Enumeration"};

static const char *phase_name(Phase phase) {
    switch (phase) {
        case PHASE_INSTANTIATED: return "instantiated";
        case PHASE_INITIALIZATION: return "initialization mode";
        case PHASE_STEP_COMPLETE: return "step complete";
        case PHASE_STEP_FAILED: return "step failed";
        case PHASE_TERMINATED: return "terminated";
        default: return "error";
    }
}

void log_message(Instance *inst, fmi2Status status, const char *category, const char *format, ...) {
    char text[512];
    va_list args;
    if (status == fmi2OK && !inst->logging_on) return;
    va_start(args, format);
    vsnprintf(text, sizeof text, format, args);
    va_end(args);
    inst->functions.logger(inst->functions.componentEnvironment, inst->name, status, category, text);
}

int event_due(fmi2Real t_event, fmi2Real t_end) {
    return t_event <= t_end + 1e-9 * fmax(1.0, fabs(t_end));
}

static unsigned long guid_hash(void) {   /* FNV-1a of MODEL_GUID */
    unsigned long hash = 2166136261UL;
    for (const char *c = MODEL_GUID; *c; ++c) hash = ((hash ^ (unsigned char)*c) * 16777619UL) & 0xffffffffUL;
    return hash;
}

static int allowed(Instance *inst, int phases, const char *function) {
    if (inst == NULL) return 0;
    if (inst->d.phase & phases) return 1;
    log_message(inst, fmi2Error, "logStatusError", "%s: not allowed in the phase '%s'", function,
                phase_name(inst->d.phase));
    return 0;
}

static int not_null(Instance *inst, const void *pointer, const char *function, const char *argument) {
    if (pointer != NULL) return 1;
    log_message(inst, fmi2Error, "logStatusError", "%s: %s is NULL", function, argument);
    return 0;
}

/* Outputs follow the inputs; before the run the states follow the parameters too. */
static void refresh(Instance *inst) {
    if (inst->d.phase & BEFORE_RUN) model_start(inst);
    model_outputs(inst);
}

static void start_values(Instance *inst, fmi2Real time) {
    memset(&inst->d, 0, sizeof inst->d);
    inst->d.magic = STATE_MAGIC ^ guid_hash();
    inst->d.phase = PHASE_INSTANTIATED;
    inst->d.time = time;
    for (size_t i = 0; i < NUMBER_OF_VARIABLES; ++i) inst->d.values[i] = VARIABLES[i].start;
    refresh(inst);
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
    const char *problem = NULL;
    if (fmuType != fmi2CoSimulation) problem = "fmi2Instantiate: only Co-Simulation (fmuType 1) is provided";
    else if (fmuGUID == NULL || strcmp(fmuGUID, MODEL_GUID) != 0)
        problem = "fmi2Instantiate: the GUID differs from the modelDescription's " MODEL_GUID;
    if (problem != NULL) {
        log_message(inst, fmi2Error, "logStatusError", "%s", problem);
        functions->freeMemory(inst->name);
        functions->freeMemory(inst);
        return NULL;
    }
    start_values(inst, 0.0);
    return inst;
}

void fmi2FreeInstance(fmi2Component c) {
    Instance *inst = c;
    if (inst == NULL) return;
    fmi2CallbackFreeMemory free_memory = inst->functions.freeMemory;
    free_memory(inst->name);
    free_memory(inst);
}

fmi2Status fmi2SetupExperiment(fmi2Component c, fmi2Boolean toleranceDefined, fmi2Real tolerance,
                               fmi2Real startTime, fmi2Boolean stopTimeDefined, fmi2Real stopTime) {
    Instance *inst = c;
    (void)toleranceDefined;
    (void)tolerance;
    if (!allowed(inst, PHASE_INSTANTIATED, "fmi2SetupExperiment")) return fmi2Error;
    if (!isfinite(startTime) || (stopTimeDefined && !(stopTime >= startTime))) {
        log_message(inst, fmi2Error, "logStatusError",
                    "fmi2SetupExperiment: startTime %.17g must be finite and stopTime %.17g not before it",
                    startTime, stopTime);
        return fmi2Error;
    }
    inst->d.time = startTime;
    inst->d.stop_time_defined = stopTimeDefined;
    inst->d.stop_time = stopTime;
    refresh(inst);
    return fmi2OK;
}

fmi2Status fmi2EnterInitializationMode(fmi2Component c) {
    Instance *inst = c;
    if (!allowed(inst, PHASE_INSTANTIATED, "fmi2EnterInitializationMode")) return fmi2Error;
    inst->d.phase = PHASE_INITIALIZATION;
    refresh(inst);
    return fmi2OK;
}

fmi2Status fmi2ExitInitializationMode(fmi2Component c) {
    Instance *inst = c;
    if (!allowed(inst, PHASE_INITIALIZATION, "fmi2ExitInitializationMode")) return fmi2Error;
    refresh(inst);
    inst->d.phase = PHASE_STEP_COMPLETE;
    return fmi2OK;
}

fmi2Status fmi2Terminate(fmi2Component c) {
    Instance *inst = c;
    if (!allowed(inst, PHASE_STEP_COMPLETE | PHASE_STEP_FAILED, "fmi2Terminate")) return fmi2Error;
    inst->d.phase = PHASE_TERMINATED;
    return fmi2OK;
}

fmi2Status fmi2Reset(fmi2Component c) {
    Instance *inst = c;
    if (!allowed(inst, ALL_PHASES, "fmi2Reset")) return fmi2Error;
    start_values(inst, 0.0);
    return fmi2OK;
}

const char *fmi2GetTypesPlatform(void) { return fmi2TypesPlatform; }

const char *fmi2GetVersion(void) { return fmi2Version; }

fmi2Status fmi2SetDebugLogging(fmi2Component c, fmi2Boolean loggingOn, size_t nCategories,
                               const fmi2String categories[]) {
    Instance *inst = c;
    if (!allowed(inst, ALL_PHASES, "fmi2SetDebugLogging")) return fmi2Error;
    for (size_t i = 0; i < nCategories; ++i) {
        if (categories == NULL || categories[i] == NULL ||
            (strcmp(categories[i], "logEvents") != 0 && strcmp(categories[i], "logStatusWarning") != 0 &&
             strcmp(categories[i], "logStatusError") != 0)) {
            log_message(inst, fmi2Error, "logStatusError",
                        "fmi2SetDebugLogging: category %zu is not one of logEvents, logStatusWarning, logStatusError",
                        i);
            return fmi2Error;
        }
    }
    inst->logging_on = loggingOn;
    return fmi2OK;
}

/* ---- get and set ---- */

static int type_matches(VariableType variable, VariableType call) {
    return variable == call || (call == TYPE_INTEGER && variable == TYPE_ENUMERATION);
}

/* The variable behind vr if it exists and has the call's type (Enumeration through Integer). */
static const Variable *lookup(Instance *inst, fmi2ValueReference vr, VariableType type, const char *function) {
    if (vr >= NUMBER_OF_VARIABLES) {
        log_message(inst, fmi2Error, "logStatusError", "%s: unknown value reference %u (at most %u)",
                    function, (unsigned)vr, (unsigned)NUMBER_OF_VARIABLES - 1);
        return NULL;
    }
    const Variable *variable = &VARIABLES[vr];
    if (!type_matches(variable->type, type)) {
        log_message(inst, fmi2Error, "logStatusError", "%s: variable %s (value reference %u) is %s, not %s",
                    function, variable->name, (unsigned)vr, TYPE_NAMES[variable->type], TYPE_NAMES[type]);
        return NULL;
    }
    return variable;
}

/* FMI 2.0 section 4.2.4 (CS): inputs in every phase before and while stepping, fixed parameters
 * before the run, tunable ones while stepping too, outputs (calculated) never. */
static int settable(Instance *inst, const Variable *variable, const char *function) {
    if (variable->causality == CAUSALITY_OUTPUT) {
        log_message(inst, fmi2Error, "logStatusError", "%s: variable %s is an output: it cannot be set", function,
                    variable->name);
        return 0;
    }
    int phases = variable->causality == CAUSALITY_INPUT || variable->tunable ? INPUT_SETTABLE : BEFORE_RUN;
    if (inst->d.phase & phases) return 1;
    log_message(inst, fmi2Error, "logStatusError", "%s: variable %s cannot be set in the phase '%s'", function,
                variable->name, phase_name(inst->d.phase));
    return 0;
}

static int valid_value(Instance *inst, const Variable *variable, VariableType type, const void *values,
                       size_t i, const char *function) {
    if (type == TYPE_INTEGER && variable->type == TYPE_ENUMERATION) {
        fmi2Integer value = ((const fmi2Integer *)values)[i];
        if (value < variable->min || value > variable->max) {
            log_message(inst, fmi2Error, "logStatusError", "%s: %d for %s is not an item value (%d..%d)",
                        function, (int)value, variable->name, (int)variable->min, (int)variable->max);
            return 0;
        }
    } else if (type == TYPE_STRING) {
        fmi2String value = ((const fmi2String *)values)[i];
        if (!not_null(inst, value, function, "a string value")) return 0;
        size_t length = strlen(value);
        if (length >= STRING_CAPACITY) {
            log_message(inst, fmi2Error, "logStatusError", "%s: a string of %zu bytes for %s (at most %d)",
                        function, length, variable->name, STRING_CAPACITY - 1);
            return 0;
        }
    }
    return 1;
}

static void store(Value *target, VariableType type, const void *values, size_t i) {
    switch (type) {
        case TYPE_REAL: target->real = ((const fmi2Real *)values)[i]; break;
        case TYPE_BOOLEAN: target->boolean = ((const fmi2Boolean *)values)[i] ? fmi2True : fmi2False; break;
        case TYPE_STRING: strcpy(target->string, ((const fmi2String *)values)[i]); break;
        default: target->integer = ((const fmi2Integer *)values)[i]; break;
    }
}

/* What a get or set call (``what``: "read" or "write") answers after its work: ``status`` as the model
 * set it, a warning or a discard logged (a discard from a get or set is a failure to the master). */
static fmi2Status answered(Instance *inst, fmi2Status status, const char *function, const char *what) {
    if (status == fmi2Warning)
        log_message(inst, fmi2Warning, "logStatusWarning", "%s: a warning from every %s (warn_%s)", function, what, what);
    else if (status != fmi2OK)
        log_message(inst, status, "logStatusDiscard", "%s: a discard from every %s (discard_%s)", function, what, what);
    return status;
}

/* All values are checked before any is applied: a refused call changes nothing. A call that sets an
 * input answers the model's write_status (one that sets parameters only, fmi2OK: a model's status
 * parameters are set with it). */
static fmi2Status set_values(Instance *inst, const fmi2ValueReference vr[], size_t nvr, const void *values,
                             VariableType type, const char *function) {
    if (!allowed(inst, INPUT_SETTABLE, function)) return fmi2Error;
    if (nvr == 0) return fmi2OK;
    if (!not_null(inst, vr, function, "vr[]") || !not_null(inst, values, function, "value[]")) return fmi2Error;
    for (size_t i = 0; i < nvr; ++i) {
        const Variable *variable = lookup(inst, vr[i], type, function);
        if (variable == NULL || !settable(inst, variable, function) ||
            !valid_value(inst, variable, type, values, i, function))
            return fmi2Error;
    }
    int inputs = 0;
    for (size_t i = 0; i < nvr; ++i) {
        store(&inst->d.values[vr[i]], type, values, i);
        inputs |= VARIABLES[vr[i]].causality == CAUSALITY_INPUT;
    }
    refresh(inst);
    return inputs ? answered(inst, inst->d.write_status, function, "write") : fmi2OK;
}

static fmi2Status get_values(Instance *inst, const fmi2ValueReference vr[], size_t nvr, void *values,
                             VariableType type, const char *function) {
    if (!allowed(inst, READABLE, function)) return fmi2Error;
    if (nvr == 0) return fmi2OK;
    if (!not_null(inst, vr, function, "vr[]") || !not_null(inst, values, function, "value[]")) return fmi2Error;
    for (size_t i = 0; i < nvr; ++i)
        if (lookup(inst, vr[i], type, function) == NULL) return fmi2Error;
    for (size_t i = 0; i < nvr; ++i) {
        Value *value = &inst->d.values[vr[i]];
        switch (type) {
            case TYPE_REAL: ((fmi2Real *)values)[i] = value->real; break;
            case TYPE_BOOLEAN: ((fmi2Boolean *)values)[i] = value->boolean; break;
            case TYPE_STRING: ((fmi2String *)values)[i] = value->string; break;
            default: ((fmi2Integer *)values)[i] = value->integer; break;
        }
    }
    return answered(inst, inst->d.read_status, function, "read");
}

fmi2Status fmi2GetReal(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, fmi2Real value[]) {
    return get_values(c, vr, nvr, value, TYPE_REAL, "fmi2GetReal");
}

fmi2Status fmi2GetInteger(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, fmi2Integer value[]) {
    return get_values(c, vr, nvr, value, TYPE_INTEGER, "fmi2GetInteger");
}

fmi2Status fmi2GetBoolean(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, fmi2Boolean value[]) {
    return get_values(c, vr, nvr, value, TYPE_BOOLEAN, "fmi2GetBoolean");
}

fmi2Status fmi2GetString(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, fmi2String value[]) {
    return get_values(c, vr, nvr, value, TYPE_STRING, "fmi2GetString");
}

fmi2Status fmi2SetReal(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, const fmi2Real value[]) {
    return set_values(c, vr, nvr, value, TYPE_REAL, "fmi2SetReal");
}

fmi2Status fmi2SetInteger(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, const fmi2Integer value[]) {
    return set_values(c, vr, nvr, value, TYPE_INTEGER, "fmi2SetInteger");
}

fmi2Status fmi2SetBoolean(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, const fmi2Boolean value[]) {
    return set_values(c, vr, nvr, value, TYPE_BOOLEAN, "fmi2SetBoolean");
}

fmi2Status fmi2SetString(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, const fmi2String value[]) {
    return set_values(c, vr, nvr, value, TYPE_STRING, "fmi2SetString");
}

/* ---- FMU state: a copy of ModelData ---- */

static int valid_state(Instance *inst, const ModelData *state, const char *function) {
    if (state->magic == (STATE_MAGIC ^ guid_hash())) return 1;
    log_message(inst, fmi2Error, "logStatusError", "%s: not a state of this model (GUID " MODEL_GUID ")", function);
    return 0;
}

/* *FMUstate itself if given (FMI 2.0: a state is overwritten in place), else a new buffer. */
static int state_buffer(Instance *inst, fmi2FMUstate *FMUstate, const char *function) {
    if (!not_null(inst, FMUstate, function, "FMUstate")) return 0;
    if (*FMUstate == NULL) *FMUstate = inst->functions.allocateMemory(1, sizeof(ModelData));
    return not_null(inst, *FMUstate, function, "the allocated state (out of memory)");
}

fmi2Status fmi2GetFMUstate(fmi2Component c, fmi2FMUstate *FMUstate) {
    Instance *inst = c;
    if (!allowed(inst, STATE_PHASES, "fmi2GetFMUstate") || !state_buffer(inst, FMUstate, "fmi2GetFMUstate"))
        return fmi2Error;
    memcpy(*FMUstate, &inst->d, sizeof(ModelData));
    return fmi2OK;
}

fmi2Status fmi2SetFMUstate(fmi2Component c, fmi2FMUstate FMUstate) {
    Instance *inst = c;
    if (!allowed(inst, STATE_PHASES, "fmi2SetFMUstate") || !not_null(inst, FMUstate, "fmi2SetFMUstate", "FMUstate") ||
        !valid_state(inst, FMUstate, "fmi2SetFMUstate"))
        return fmi2Error;
    memcpy(&inst->d, FMUstate, sizeof(ModelData));
    return fmi2OK;
}

fmi2Status fmi2FreeFMUstate(fmi2Component c, fmi2FMUstate *FMUstate) {
    Instance *inst = c;
    if (!allowed(inst, ALL_PHASES, "fmi2FreeFMUstate")) return fmi2Error;
    if (FMUstate == NULL || *FMUstate == NULL) return fmi2OK;
    inst->functions.freeMemory(*FMUstate);
    *FMUstate = NULL;
    return fmi2OK;
}

fmi2Status fmi2SerializedFMUstateSize(fmi2Component c, fmi2FMUstate FMUstate, size_t *size) {
    Instance *inst = c;
    if (!allowed(inst, STATE_PHASES, "fmi2SerializedFMUstateSize") ||
        !not_null(inst, FMUstate, "fmi2SerializedFMUstateSize", "FMUstate") ||
        !not_null(inst, size, "fmi2SerializedFMUstateSize", "size"))
        return fmi2Error;
    *size = sizeof(ModelData);
    return fmi2OK;
}

static int valid_size(Instance *inst, size_t size, const char *function) {
    if (size == sizeof(ModelData)) return 1;
    log_message(inst, fmi2Error, "logStatusError", "%s: size %zu is not the state size %zu", function, size,
                sizeof(ModelData));
    return 0;
}

fmi2Status fmi2SerializeFMUstate(fmi2Component c, fmi2FMUstate FMUstate, fmi2Byte serializedState[], size_t size) {
    Instance *inst = c;
    const char *function = "fmi2SerializeFMUstate";
    if (!allowed(inst, STATE_PHASES, function) || !not_null(inst, FMUstate, function, "FMUstate") ||
        !not_null(inst, serializedState, function, "serializedState") || !valid_size(inst, size, function))
        return fmi2Error;
    memcpy(serializedState, FMUstate, sizeof(ModelData));
    return fmi2OK;
}

fmi2Status fmi2DeSerializeFMUstate(fmi2Component c, const fmi2Byte serializedState[], size_t size,
                                   fmi2FMUstate *FMUstate) {
    Instance *inst = c;
    const char *function = "fmi2DeSerializeFMUstate";
    ModelData state;
    if (!allowed(inst, STATE_PHASES, function) || !not_null(inst, serializedState, function, "serializedState") ||
        !valid_size(inst, size, function))
        return fmi2Error;
    memcpy(&state, serializedState, sizeof state);
    if (!valid_state(inst, &state, function) || !state_buffer(inst, FMUstate, function)) return fmi2Error;
    memcpy(*FMUstate, &state, sizeof state);
    return fmi2OK;
}

/* ---- not provided (the modelDescription says so) ---- */

static fmi2Status not_provided(fmi2Component c, const char *function) {
    Instance *inst = c;
    if (inst != NULL) log_message(inst, fmi2Error, "logStatusError", "%s: not provided by this FMU", function);
    return fmi2Error;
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

fmi2Status fmi2CancelStep(fmi2Component c) { return not_provided(c, "fmi2CancelStep (no asynchronous step)"); }

/* ---- stepping ---- */

fmi2Status fmi2DoStep(fmi2Component c, fmi2Real currentCommunicationPoint, fmi2Real communicationStepSize,
                      fmi2Boolean noSetFMUStatePriorToCurrentPoint) {
    Instance *inst = c;
    fmi2Real t = currentCommunicationPoint, h = communicationStepSize, t_end = t + h;
    if (!allowed(inst, PHASE_STEP_COMPLETE, "fmi2DoStep")) return fmi2Error;
    inst->d.no_set_prior = noSetFMUStatePriorToCurrentPoint;
    const char *problem = NULL;
    if (!(h > 0.0) || !isfinite(t_end)) problem = "communicationStepSize must be > 0 and the step end finite";
    else if (fabs(t - inst->d.time) > 1e-9 * fmax(1.0, fabs(inst->d.time)))
        problem = "currentCommunicationPoint differs from the FMU's time";
    else if (inst->d.stop_time_defined && !event_due(t_end, inst->d.stop_time))
        problem = "the step ends after the stop time given to fmi2SetupExperiment";
    if (problem != NULL) {
        log_message(inst, fmi2Error, "logStatusError",
                    "fmi2DoStep(%.17g, %.17g): %s (FMU time %.17g, stop time %.17g)", t, h, problem,
                    inst->d.time, inst->d.stop_time_defined ? inst->d.stop_time : INFINITY);
        return fmi2Error;
    }
    StepResult result = model_step(inst, t_end);
    switch (result) {
        case STEP_OK:
        case STEP_WARNING:
            inst->d.time = t_end;
            model_outputs(inst);
            return result == STEP_OK ? fmi2OK : fmi2Warning;
        case STEP_TERMINATE:
            inst->d.terminated = fmi2True;
            inst->d.phase = PHASE_STEP_FAILED;
            model_outputs(inst);
            log_message(inst, fmi2OK, "logEvents", "fmi2DoStep: the model asks to terminate at t = %.17g",
                        inst->d.time);
            return fmi2Discard;
        case STEP_DISCARD:
            inst->d.phase = PHASE_STEP_FAILED;
            model_outputs(inst);
            log_message(inst, fmi2Discard, "logStatusError",
                        "fmi2DoStep: the model cannot go on from t = %.17g (no termination asked)", inst->d.time);
            return fmi2Discard;
        case STEP_REFUSED:  /* the model logged the error: the last message, as pythonfmu's */
            inst->d.terminated = fmi2True;
            inst->d.phase = PHASE_STEP_FAILED;
            model_outputs(inst);
            return fmi2Discard;
        default:
            inst->d.phase = PHASE_ERROR;
            return fmi2Error;
    }
}

/* ---- status (FMI 2.0 section 4.2.3) ---- */

static fmi2Status no_status(Instance *inst, const char *function, int kind) {
    log_message(inst, fmi2Discard, "logStatusError", "%s: status kind %d is not provided", function, kind);
    return fmi2Discard;
}

fmi2Status fmi2GetStatus(fmi2Component c, const fmi2StatusKind s, fmi2Status *value) {
    (void)value;
    if (!allowed(c, STATUS_PHASES, "fmi2GetStatus")) return fmi2Error;
    return no_status(c, "fmi2GetStatus (no asynchronous step)", s);
}

fmi2Status fmi2GetRealStatus(fmi2Component c, const fmi2StatusKind s, fmi2Real *value) {
    Instance *inst = c;
    if (!allowed(inst, STATUS_PHASES, "fmi2GetRealStatus") || !not_null(inst, value, "fmi2GetRealStatus", "value"))
        return fmi2Error;
    if (s != fmi2LastSuccessfulTime) return no_status(inst, "fmi2GetRealStatus", s);
    *value = inst->d.time;
    return fmi2OK;
}

fmi2Status fmi2GetIntegerStatus(fmi2Component c, const fmi2StatusKind s, fmi2Integer *value) {
    (void)value;
    if (!allowed(c, STATUS_PHASES, "fmi2GetIntegerStatus")) return fmi2Error;
    return no_status(c, "fmi2GetIntegerStatus", s);
}

fmi2Status fmi2GetBooleanStatus(fmi2Component c, const fmi2StatusKind s, fmi2Boolean *value) {
    Instance *inst = c;
    if (!allowed(inst, STATUS_PHASES, "fmi2GetBooleanStatus") ||
        !not_null(inst, value, "fmi2GetBooleanStatus", "value"))
        return fmi2Error;
    if (s != fmi2Terminated) return no_status(inst, "fmi2GetBooleanStatus", s);
    *value = inst->d.terminated;
    return fmi2OK;
}

fmi2Status fmi2GetStringStatus(fmi2Component c, const fmi2StatusKind s, fmi2String *value) {
    (void)value;
    if (!allowed(c, STATUS_PHASES, "fmi2GetStringStatus")) return fmi2Error;
    return no_status(c, "fmi2GetStringStatus", s);
}
