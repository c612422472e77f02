/* A host that drives one native FMU, linked with its sources, through the hostile cases of the Python
 * test matrices (test_robustness, test_hostile_state, test_native_state): every parameter set to NaN,
 * infinities, -1 and 0; non-finite inputs; bad step sizes and communication points; unknown value
 * references and NULL arrays; states that are truncated, extended, flipped byte by byte, random with a
 * correct checksum, another instance's, freed or never ours. Built by tests/test_native_sanitizers.py
 * with AddressSanitizer and UndefinedBehaviorSanitizer: any report fails the run. The driver itself
 * checks only that the FMU answers (it must never crash, read out of bounds or leak); the statuses
 * and messages are the Python tests' business. Prints "done" at the end. */
#include <math.h>
#include <stdarg.h>
#include <stdint.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "framework.h"

static unsigned long messages;

static void logger(fmi2ComponentEnvironment env, fmi2String name, fmi2Status status, fmi2String category,
                   fmi2String message, ...) {
    char text[2048];
    va_list args;
    (void)env, (void)name, (void)status, (void)category;
    va_start(args, message);
    vsnprintf(text, sizeof text, message, args);
    va_end(args);
    messages += strlen(text) > 0;
}

static const fmi2CallbackFunctions CALLBACKS = {logger, calloc, free, NULL, NULL};

static fmi2Component fresh(void) {
    fmi2Component c = fmi2Instantiate("hostile", fmi2CoSimulation, MODEL_GUID, "", &CALLBACKS, fmi2False, fmi2True);
    if (c == NULL) {
        fprintf(stderr, "fmi2Instantiate failed\n");
        exit(1);
    }
    return c;
}

static void initialize(fmi2Component c) {
    fmi2SetupExperiment(c, fmi2False, 0.0, 0.0, fmi2False, 0.0);
    fmi2EnterInitializationMode(c);
    fmi2ExitInitializationMode(c);
}

static void set_value(fmi2Component c, fmi2ValueReference vr, double value) {
    fmi2Integer i = (fmi2Integer)(isfinite(value) && fabs(value) < 1e9 ? value : -7);
    fmi2Boolean b = value != 0.0;
    switch (VARIABLES[vr].type) {
        case TYPE_REAL: fmi2SetReal(c, &vr, 1, &value); break;
        case TYPE_INTEGER: fmi2SetInteger(c, &vr, 1, &i); break;
        default: fmi2SetBoolean(c, &vr, 1, &b); break;
    }
}

static void read_all(fmi2Component c) {
    for (fmi2ValueReference vr = 0; vr < NUMBER_OF_VARIABLES; ++vr) {
        fmi2Real r;
        fmi2Integer i;
        fmi2Boolean b;
        fmi2GetReal(c, &vr, 1, &r);
        fmi2GetInteger(c, &vr, 1, &i);
        fmi2GetBoolean(c, &vr, 1, &b);
    }
}

static const double HOSTILE[] = {NAN, INFINITY, -INFINITY, -1.0, 0.0, 1e-320, 1e300, -1e300, 1.7e308, 5e-324};
#define N_HOSTILE (sizeof HOSTILE / sizeof HOSTILE[0])

static void parameters_and_inputs(void) {
    for (fmi2ValueReference vr = 0; vr < NUMBER_OF_VARIABLES; ++vr)
        for (size_t k = 0; k < N_HOSTILE; ++k) {
            fmi2Component c = fresh();
            fmi2SetupExperiment(c, fmi2False, 0.0, 0.0, fmi2False, 0.0);
            fmi2EnterInitializationMode(c);
            set_value(c, vr, HOSTILE[k]);
            read_all(c);
            if (fmi2ExitInitializationMode(c) != fmi2OK) set_value(c, vr, VARIABLES[vr].start);
            fmi2ExitInitializationMode(c);
            for (int s = 0; s < 3; ++s) {
                set_value(c, vr, HOSTILE[(k + (size_t)s) % N_HOSTILE]);   /* inputs, tunables mid-run, refusals */
                fmi2DoStep(c, s * 1e-3, s == 1 ? 1e3 : 1e-3, fmi2True);
                read_all(c);
            }
            fmi2Terminate(c);
            fmi2FreeInstance(c);
        }
}

static void calls(void) {
    static const double steps[] = {0.0, -1e-3, NAN, INFINITY, 1e-300, 1e300};
    static const double points[] = {NAN, INFINITY, -1.0, 1e300, 1e-3};
    fmi2Component c = fresh();
    fmi2DoStep(c, 0.0, 1e-3, fmi2True);            /* before initialization */
    fmi2ExitInitializationMode(c);                   /* out of order */
    initialize(c);
    fmi2SetupExperiment(c, fmi2False, 0.0, 0.0, fmi2False, 0.0);
    fmi2EnterInitializationMode(c);
    for (size_t i = 0; i < sizeof steps / sizeof steps[0]; ++i) fmi2DoStep(c, 0.0, steps[i], fmi2True);
    for (size_t i = 0; i < sizeof points / sizeof points[0]; ++i) fmi2DoStep(c, points[i], 1e-3, fmi2True);
    fmi2ValueReference unknown[3] = {4242, 0xffffffffu, NUMBER_OF_VARIABLES};
    double reals[3] = {1.0, 2.0, 3.0};
    fmi2Integer ints[3] = {1, 2, 3};
    fmi2Boolean bools[3] = {1, 0, 1};
    fmi2String strings[3] = {"a", "b", "c"};
    for (int i = 0; i < 3; ++i) {   /* each alone, and the three together */
        fmi2GetReal(c, unknown + i, 1, reals);
        fmi2SetReal(c, unknown + i, 1, reals);
        fmi2GetInteger(c, unknown + i, 1, ints);
        fmi2SetInteger(c, unknown + i, 1, ints);
        fmi2GetBoolean(c, unknown + i, 1, bools);
        fmi2SetBoolean(c, unknown + i, 1, bools);
    }
    fmi2GetReal(c, unknown, 3, reals);
    fmi2SetReal(c, unknown, 3, reals);
    fmi2GetString(c, unknown, 3, strings);
    fmi2SetString(c, unknown, 3, strings);
    fmi2GetReal(c, NULL, 3, reals);
    fmi2SetReal(c, unknown, 3, NULL);
    fmi2ValueReference first = 0;
    fmi2GetReal(c, &first, 1, NULL);
    fmi2GetInteger(c, &first, 1, NULL);
    fmi2GetBoolean(c, &first, 1, NULL);
    fmi2SetBoolean(c, &first, 1, NULL);
    fmi2SetInteger(c, NULL, 100000, NULL);
    fmi2ValueReference many[1000];
    fmi2Integer many_ints[1000];
    for (int i = 0; i < 1000; ++i) many[i] = (fmi2ValueReference)(i % NUMBER_OF_VARIABLES), many_ints[i] = i;
    fmi2SetInteger(c, many, 1000, many_ints);
    const fmi2String categories[2] = {"logAll", "nonsense"};
    fmi2SetDebugLogging(c, fmi2True, 2, categories);
    fmi2SetDebugLogging(c, fmi2True, 1, NULL);
    fmi2Real status_time;
    fmi2Boolean terminated;
    fmi2Status status;
    fmi2GetRealStatus(c, fmi2LastSuccessfulTime, &status_time);
    fmi2GetBooleanStatus(c, fmi2Terminated, &terminated);
    fmi2GetStatus(c, fmi2DoStepStatus, &status);
    fmi2GetRealStatus(c, fmi2LastSuccessfulTime, NULL);
    fmi2CancelStep(c);
    fmi2GetDirectionalDerivative(c, NULL, 0, NULL, 0, NULL, NULL);
    for (int k = 0; k < 2000; ++k) fmi2DoStep(c, k * 1e-3, 1e-3, fmi2True);
    fmi2Terminate(c);
    fmi2DoStep(c, 2.0, 1e-3, fmi2True);
    fmi2Reset(c);
    initialize(c);
    fmi2FreeInstance(c);
    fmi2FreeInstance(NULL);
    fmi2DoStep(NULL, 0.0, 1e-3, fmi2True);
    if (fmi2Instantiate("bad", fmi2CoSimulation, "not the guid", "", &CALLBACKS, 0, 1) != NULL ||
        fmi2Instantiate("bad", fmi2ModelExchange, MODEL_GUID, "", &CALLBACKS, 0, 1) != NULL ||
        fmi2Instantiate(NULL, fmi2CoSimulation, MODEL_GUID, "", &CALLBACKS, 0, 1) != NULL ||
        fmi2Instantiate("bad", fmi2CoSimulation, NULL, "", &CALLBACKS, 0, 1) != NULL ||
        fmi2Instantiate("bad", fmi2CoSimulation, MODEL_GUID, "", NULL, 0, 1) != NULL) {
        fprintf(stderr, "a bad fmi2Instantiate was accepted\n");
        exit(1);
    }
}

static uint32_t crc32(const unsigned char *bytes, size_t n) {   /* zlib's, to craft states */
    uint32_t crc = 0xffffffffu;
    for (size_t i = 0; i < n; ++i) {
        crc ^= bytes[i];
        for (int k = 0; k < 8; ++k) crc = (crc >> 1) ^ (0xedb88320u & (0u - (crc & 1u)));
    }
    return ~crc;
}

static void try_blob(fmi2Component c, const unsigned char *blob, size_t size) {
    fmi2FMUstate state = NULL;
    if (fmi2DeSerializeFMUstate(c, (const fmi2Byte *)blob, size, &state) == fmi2OK) {
        fmi2SetFMUstate(c, state);
        read_all(c);
        fmi2DoStep(c, 0.0, 1e-3, fmi2True);
        fmi2FreeFMUstate(c, &state);
    }
}

static void states(void) {
    fmi2Component c = fresh(), other = fresh();
    initialize(c);
    initialize(other);
    for (int k = 0; k < 3; ++k) fmi2DoStep(c, k * 1e-3, 1e-3, fmi2True);
    fmi2FMUstate state = NULL, foreign = NULL;
    size_t size = 0;
    fmi2GetFMUstate(c, &state);
    fmi2GetFMUstate(c, &state);                         /* overwritten in place */
    fmi2GetFMUstate(other, &foreign);
    fmi2SetFMUstate(c, foreign);                        /* another instance's */
    fmi2SetFMUstate(c, (fmi2FMUstate)&size);            /* never a state at all */
    fmi2SetFMUstate(c, NULL);
    fmi2SerializedFMUstateSize(c, state, &size);
    fmi2SerializedFMUstateSize(c, foreign, &size);
    unsigned char *valid = malloc(size), *blob = malloc(size + 1);
    fmi2SerializeFMUstate(c, state, (fmi2Byte *)valid, size);
    fmi2SerializeFMUstate(c, state, (fmi2Byte *)blob, size - 1);   /* too small a buffer */
    try_blob(c, valid, size);
    for (size_t cut = 0; cut <= size + 1; cut += 7) {      /* truncated and extended */
        memcpy(blob, valid, size);
        blob[size] = 0;
        try_blob(c, blob, cut);
    }
    for (size_t i = 0; i < size; ++i) {                  /* every byte flipped */
        memcpy(blob, valid, size);
        blob[i] ^= 0xff;
        try_blob(c, blob, size);
    }
    srand(20);
    for (int trial = 0; trial < 20000; ++trial) {        /* random contents with a correct checksum */
        memcpy(blob, valid, size);
        int changes = 1 + rand() % 8;
        for (int k = 0; k < changes; ++k) {
            size_t at = 16 + (size_t)rand() % (size - 20);
            blob[at] = (unsigned char)rand();
        }
        uint32_t crc = crc32(blob, size - 4);
        for (int i = 0; i < 4; ++i) blob[size - 4 + (size_t)i] = (unsigned char)(crc >> (8 * i));
        try_blob(c, blob, size);
        fmi2SetFMUstate(c, state);
    }
    unsigned char deep[100000];
    memset(deep, '[', sizeof deep);
    try_blob(c, deep, sizeof deep);
    try_blob(c, deep, 0);
    fmi2DeSerializeFMUstate(c, NULL, size, &state);
    fmi2DeSerializeFMUstate(c, (const fmi2Byte *)valid, size, NULL);
    fmi2FMUstate kept = NULL, live = NULL;
    fmi2GetFMUstate(c, &kept);                          /* left for fmi2FreeInstance to free */
    fmi2GetFMUstate(c, &live);
    fmi2FreeFMUstate(c, &state);
    fmi2FreeFMUstate(c, &foreign);                       /* not ours: refused */
    fmi2FreeFMUstate(other, &foreign);
    fmi2Reset(c);
    fmi2SetFMUstate(c, live);                           /* taken before the reset */
    fmi2FreeFMUstate(c, &live);
    free(valid);
    free(blob);
    fmi2FreeInstance(c);
    fmi2FreeInstance(other);
}

int main(void) {
    parameters_and_inputs();
    calls();
    states();
    if (messages == 0) {
        fprintf(stderr, "no message was logged\n");
        return 1;
    }
    printf("done (%lu messages)\n", messages);
    return 0;
}
