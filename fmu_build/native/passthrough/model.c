/* The benchmark's native floor (fmu_build/slaves/passthrough.py PassthroughSlave in C): one Real input u,
 * one Real output y, y = u at each step (y(t_k+1) = u(t_k)), none of the framework's checks and no
 * physics: what any native FMU costs per FMI call. Standalone: no core/, no framework/. */
#include <stdlib.h>
#include <string.h>

#include "fmi2Functions.h"
#include "variables.h"

typedef struct {
    double u, y, time;
} Passthrough;

const char *fmi2GetTypesPlatform(void) { return fmi2TypesPlatform; }
const char *fmi2GetVersion(void) { return fmi2Version; }

fmi2Status fmi2SetDebugLogging(fmi2Component c, fmi2Boolean on, size_t n, const fmi2String categories[]) {
    (void)c; (void)on; (void)n; (void)categories;
    return fmi2OK;
}

fmi2Component fmi2Instantiate(fmi2String name, fmi2Type type, fmi2String guid, fmi2String location,
                              const fmi2CallbackFunctions *functions, fmi2Boolean visible, fmi2Boolean logging) {
    (void)name; (void)location; (void)functions; (void)visible; (void)logging;
    if (type != fmi2CoSimulation || guid == NULL || strcmp(guid, MODEL_GUID) != 0) return NULL;
    return calloc(1, sizeof(Passthrough));
}

void fmi2FreeInstance(fmi2Component c) { free(c); }

fmi2Status fmi2SetupExperiment(fmi2Component c, fmi2Boolean tolerance_defined, fmi2Real tolerance,
                               fmi2Real start, fmi2Boolean stop_defined, fmi2Real stop) {
    (void)tolerance_defined; (void)tolerance; (void)stop_defined; (void)stop;
    ((Passthrough *)c)->time = start;
    return fmi2OK;
}

fmi2Status fmi2EnterInitializationMode(fmi2Component c) { (void)c; return fmi2OK; }
fmi2Status fmi2ExitInitializationMode(fmi2Component c) { (void)c; return fmi2OK; }
fmi2Status fmi2Terminate(fmi2Component c) { (void)c; return fmi2OK; }

fmi2Status fmi2Reset(fmi2Component c) {
    memset(c, 0, sizeof(Passthrough));
    return fmi2OK;
}

fmi2Status fmi2GetReal(fmi2Component c, const fmi2ValueReference vr[], size_t n, fmi2Real value[]) {
    const Passthrough *p = c;
    for (size_t i = 0; i < n; ++i) {
        if (vr[i] == VR_u) value[i] = p->u;
        else if (vr[i] == VR_y) value[i] = p->y;
        else return fmi2Error;
    }
    return fmi2OK;
}

fmi2Status fmi2SetReal(fmi2Component c, const fmi2ValueReference vr[], size_t n, const fmi2Real value[]) {
    Passthrough *p = c;
    for (size_t i = 0; i < n; ++i) {
        if (vr[i] != VR_u) return fmi2Error;
        p->u = value[i];
    }
    return fmi2OK;
}

fmi2Status fmi2DoStep(fmi2Component c, fmi2Real t, fmi2Real h, fmi2Boolean no_prior_state) {
    Passthrough *p = c;
    (void)t; (void)no_prior_state;
    p->y = p->u;
    p->time += h;
    return fmi2OK;
}

/* ---- the rest of FMI 2.0 Co-Simulation: no Integer, Boolean or String variables, no FMU state ---- */
#define REFUSED(...) { (void)c; __VA_ARGS__; return fmi2Error; }
fmi2Status fmi2GetInteger(fmi2Component c, const fmi2ValueReference vr[], size_t n, fmi2Integer v[])
    REFUSED((void)vr, (void)n, (void)v)
fmi2Status fmi2GetBoolean(fmi2Component c, const fmi2ValueReference vr[], size_t n, fmi2Boolean v[])
    REFUSED((void)vr, (void)n, (void)v)
fmi2Status fmi2GetString(fmi2Component c, const fmi2ValueReference vr[], size_t n, fmi2String v[])
    REFUSED((void)vr, (void)n, (void)v)
fmi2Status fmi2SetInteger(fmi2Component c, const fmi2ValueReference vr[], size_t n, const fmi2Integer v[])
    REFUSED((void)vr, (void)n, (void)v)
fmi2Status fmi2SetBoolean(fmi2Component c, const fmi2ValueReference vr[], size_t n, const fmi2Boolean v[])
    REFUSED((void)vr, (void)n, (void)v)
fmi2Status fmi2SetString(fmi2Component c, const fmi2ValueReference vr[], size_t n, const fmi2String v[])
    REFUSED((void)vr, (void)n, (void)v)
fmi2Status fmi2GetFMUstate(fmi2Component c, fmi2FMUstate *s) REFUSED((void)s)
fmi2Status fmi2SetFMUstate(fmi2Component c, fmi2FMUstate s) REFUSED((void)s)
fmi2Status fmi2FreeFMUstate(fmi2Component c, fmi2FMUstate *s) REFUSED((void)s)
fmi2Status fmi2SerializedFMUstateSize(fmi2Component c, fmi2FMUstate s, size_t *n) REFUSED((void)s, (void)n)
fmi2Status fmi2SerializeFMUstate(fmi2Component c, fmi2FMUstate s, fmi2Byte b[], size_t n)
    REFUSED((void)s, (void)b, (void)n)
fmi2Status fmi2DeSerializeFMUstate(fmi2Component c, const fmi2Byte b[], size_t n, fmi2FMUstate *s)
    REFUSED((void)b, (void)n, (void)s)
fmi2Status fmi2GetDirectionalDerivative(fmi2Component c, const fmi2ValueReference u[], size_t nu,
                                        const fmi2ValueReference z[], size_t nz, const fmi2Real dv[], fmi2Real dz[])
    REFUSED((void)u, (void)nu, (void)z, (void)nz, (void)dv, (void)dz)
fmi2Status fmi2SetRealInputDerivatives(fmi2Component c, const fmi2ValueReference vr[], size_t n,
                                       const fmi2Integer order[], const fmi2Real v[])
    REFUSED((void)vr, (void)n, (void)order, (void)v)
fmi2Status fmi2GetRealOutputDerivatives(fmi2Component c, const fmi2ValueReference vr[], size_t n,
                                        const fmi2Integer order[], fmi2Real v[])
    REFUSED((void)vr, (void)n, (void)order, (void)v)
fmi2Status fmi2CancelStep(fmi2Component c) REFUSED()
fmi2Status fmi2GetStatus(fmi2Component c, const fmi2StatusKind k, fmi2Status *v) REFUSED((void)k, (void)v)
fmi2Status fmi2GetRealStatus(fmi2Component c, const fmi2StatusKind k, fmi2Real *v) REFUSED((void)k, (void)v)
fmi2Status fmi2GetIntegerStatus(fmi2Component c, const fmi2StatusKind k, fmi2Integer *v) REFUSED((void)k, (void)v)
fmi2Status fmi2GetBooleanStatus(fmi2Component c, const fmi2StatusKind k, fmi2Boolean *v) REFUSED((void)k, (void)v)
fmi2Status fmi2GetStringStatus(fmi2Component c, const fmi2StatusKind k, fmi2String *v) REFUSED((void)k, (void)v)
