/* The FMU state formats. Serialized (version 1), little-endian, SERIALIZED_SIZE bytes:
 *
 *   0  "BSST"                 magic
 *   4  u16 version (1)        u16 number of variables
 *   8  u32 model tag          FNV-1a of the model identifier: another model's state is refused
 *  12  u32 size               SERIALIZED_SIZE
 *  16  u32 phase              f64 time [s]
 *  28  f64 values[N]          parameters and inputs by value reference (outputs 0)
 *      u32 number pending     then N slots (u32 value reference, f64 value), unused ones all zero
 *      f64 state[S]           the model's state (plant: theta, omega, p, mode; controller: integral, w0..w3)
 *      u32 CRC-32             of every byte before it (zlib's polynomial)
 *
 * A blob of any other size is refused before a byte of it is read; the header, the checksum and the
 * ranges are checked before anything is copied, and the values are checked as fmi2Set* would at
 * fmi2SetFMUstate. */
#include <stdint.h>
#include <stdio.h>
#include <string.h>

#include "state_format.h"

#define STATE_MAGIC 0x54535342UL   /* the bytes "BSST" read as a little-endian u32 */

struct FmuState {
    FmuState *next;
    const Instance *owner;
    unsigned long generation;
    ModelData d;
};

FmuState *fmu_state_new(Instance *inst) {
    FmuState *state = inst->functions.allocateMemory(1, sizeof(FmuState));
    if (state == NULL) return NULL;
    state->next = inst->states;
    inst->states = state;
    return state;
}

FmuState *fmu_state_owned(const Instance *inst, const void *pointer) {
    for (FmuState *s = inst->states; s != NULL; s = s->next)
        if ((const void *)s == pointer) return s;
    return NULL;
}

FmuState *fmu_state_next(const FmuState *state) { return state->next; }

int fmu_state_free(Instance *inst, void *pointer) {
    for (FmuState **link = &inst->states; *link != NULL; link = &(*link)->next)
        if ((void *)*link == pointer) {
            FmuState *s = *link;
            *link = s->next;
            inst->functions.freeMemory(s);
            return 1;
        }
    return 0;
}

void fmu_state_store(FmuState *state, const Instance *owner, const ModelData *d) {
    state->owner = owner;
    state->generation = owner != NULL ? owner->generation : 0;
    state->d = *d;
}

int fmu_state_load(const FmuState *state, const Instance *inst, ModelData *d) {
    if (state->owner != NULL && state->generation != inst->generation) return 0;
    *d = state->d;
    return 1;
}

/* ---- bytes ---- */

static uint32_t model_tag(void) {
    uint32_t hash = 2166136261u;
    for (const char *c = MODEL_IDENTIFIER; *c; ++c) hash = (hash ^ (unsigned char)*c) * 16777619u;
    return hash;
}

static uint32_t crc32(const unsigned char *bytes, size_t n) {
    uint32_t crc = 0xffffffffu;
    for (size_t i = 0; i < n; ++i) {
        crc ^= bytes[i];
        for (int k = 0; k < 8; ++k) crc = (crc >> 1) ^ (0xedb88320u & (0u - (crc & 1u)));
    }
    return ~crc;
}

static unsigned char *put_u32(unsigned char *p, uint32_t x) {
    for (int i = 0; i < 4; ++i) p[i] = (unsigned char)(x >> (8 * i));
    return p + 4;
}

static unsigned char *put_f64(unsigned char *p, double x) {
    uint64_t bits;
    memcpy(&bits, &x, sizeof bits);
    for (int i = 0; i < 8; ++i) p[i] = (unsigned char)(bits >> (8 * i));
    return p + 8;
}

static uint32_t get_u32(const unsigned char **p) {
    uint32_t x = 0;
    for (int i = 0; i < 4; ++i) x |= (uint32_t)(*p)[i] << (8 * i);
    *p += 4;
    return x;
}

static double get_f64(const unsigned char **p) {
    uint64_t bits = 0;
    double x;
    for (int i = 0; i < 8; ++i) bits |= (uint64_t)(*p)[i] << (8 * i);
    *p += 8;
    memcpy(&x, &bits, sizeof x);
    return x;
}

void serialize_state(const FmuState *state, unsigned char out[SERIALIZED_SIZE]) {
    const ModelData *d = &state->d;
    unsigned char *p = put_u32(out, STATE_MAGIC);
    p = put_u32(p, STATE_FORMAT_VERSION | ((uint32_t)NUMBER_OF_VARIABLES << 16));
    p = put_u32(p, model_tag());
    p = put_u32(p, SERIALIZED_SIZE);
    p = put_u32(p, (uint32_t)d->phase);
    p = put_f64(p, d->time);
    for (int i = 0; i < NUMBER_OF_VARIABLES; ++i) p = put_f64(p, VARIABLES[i].causality == CAUSALITY_OUTPUT ? 0.0 : d->values[i]);
    p = put_u32(p, (uint32_t)d->n_pending);
    for (int i = 0; i < NUMBER_OF_VARIABLES; ++i) {
        p = put_u32(p, i < d->n_pending ? (uint32_t)d->pending_vr[i] : 0u);
        p = put_f64(p, i < d->n_pending ? d->pending_value[i] : 0.0);
    }
    for (int i = 0; i < MODEL_STATE_SIZE; ++i) p = put_f64(p, d->state[i]);
    put_u32(p, crc32(out, (size_t)(p - out)));
}

int deserialize_state(const unsigned char *bytes, size_t size, ModelData *d, char *why, size_t n) {
    if (size != SERIALIZED_SIZE) {
        snprintf(why, n, "%zu bytes, not the %d bytes of a %s state of format version %d", size, SERIALIZED_SIZE,
                 MODEL_IDENTIFIER, STATE_FORMAT_VERSION);
        return 0;
    }
    const unsigned char *p = bytes;
    uint32_t magic = get_u32(&p), version = get_u32(&p), tag = get_u32(&p), declared = get_u32(&p);
    if (magic != STATE_MAGIC) {
        snprintf(why, n, "no state magic \"BSST\" at its start");
        return 0;
    }
    if ((version & 0xffffu) != STATE_FORMAT_VERSION || (version >> 16) != NUMBER_OF_VARIABLES) {
        snprintf(why, n, "format version %lu with %lu variables, not version %d with %d",
                 (unsigned long)(version & 0xffffu), (unsigned long)(version >> 16), STATE_FORMAT_VERSION,
                 NUMBER_OF_VARIABLES);
        return 0;
    }
    if (tag != model_tag()) {
        snprintf(why, n, "not a %s state (model tag %08lx)", MODEL_IDENTIFIER, (unsigned long)tag);
        return 0;
    }
    if (declared != SERIALIZED_SIZE) {
        snprintf(why, n, "its header declares %lu bytes, not %d", (unsigned long)declared, SERIALIZED_SIZE);
        return 0;
    }
    const unsigned char *end = bytes + SERIALIZED_SIZE - 4;
    uint32_t stored = 0;
    for (int i = 0; i < 4; ++i) stored |= (uint32_t)end[i] << (8 * i);
    if (stored != crc32(bytes, SERIALIZED_SIZE - 4)) {
        snprintf(why, n, "its CRC-32 does not match its contents: the state is corrupted");
        return 0;
    }
    uint32_t phase = get_u32(&p);
    if (phase >= PHASE_COUNT) {
        snprintf(why, n, "_phase = %lu is not one of 0..%d", (unsigned long)phase, PHASE_COUNT - 1);
        return 0;
    }
    memset(d, 0, sizeof *d);
    d->phase = (Phase)phase;
    d->time = get_f64(&p);
    for (int i = 0; i < NUMBER_OF_VARIABLES; ++i) d->values[i] = get_f64(&p);
    uint32_t pending = get_u32(&p);
    if (pending > NUMBER_OF_VARIABLES) {
        snprintf(why, n, "%lu pending values, more than the %d variables", (unsigned long)pending, NUMBER_OF_VARIABLES);
        return 0;
    }
    d->n_pending = (int)pending;
    for (int i = 0; i < NUMBER_OF_VARIABLES; ++i) {
        uint32_t vr = get_u32(&p);
        double value = get_f64(&p);
        if (i >= d->n_pending) {
            if (vr != 0 || value != 0.0) {
                snprintf(why, n, "an unused pending slot (%d) is not zero", i);
                return 0;
            }
            continue;
        }
        if (vr >= NUMBER_OF_VARIABLES) {
            snprintf(why, n, "_pending sets value reference %lu, which is not a parameter of %s", (unsigned long)vr,
                     MODEL_IDENTIFIER);
            return 0;
        }
        d->pending_vr[i] = (int)vr;
        d->pending_value[i] = value;
    }
    for (int i = 0; i < MODEL_STATE_SIZE; ++i) d->state[i] = get_f64(&p);
    return 1;
}
