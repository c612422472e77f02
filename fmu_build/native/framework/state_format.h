/* FMU states of the native FMUs: in memory (a copy of ModelData, kept in a list of the instance that
 * made it, so that a pointer the host passes is compared, never read, until it is known to be ours) and
 * serialized (a fixed-size little-endian record, versioned and checksummed; see state_format.c). */
#ifndef BALLSCREW_STATE_FORMAT_H
#define BALLSCREW_STATE_FORMAT_H

#include "framework.h"

#define STATE_FORMAT_VERSION 1
/* magic, version, variables, model tag, size (16) + phase (4) + time (8) + values (8 each) + number pending
 * (4) + pending (vr 4 + value 8 each) + model state (8 each) + CRC-32 (4) */
#define SERIALIZED_SIZE (36 + 20 * NUMBER_OF_VARIABLES + 8 * MODEL_STATE_SIZE)

FmuState *fmu_state_new(Instance *inst);
FmuState *fmu_state_owned(const Instance *inst, const void *pointer);   /* NULL unless in inst's list */
FmuState *fmu_state_next(const FmuState *state);
int fmu_state_free(Instance *inst, void *pointer);                       /* 0 if not in inst's list */
/* owner NULL: a deserialized state, which the instance restores whatever its generation. */
void fmu_state_store(FmuState *state, const Instance *owner, const ModelData *d);
int fmu_state_load(const FmuState *state, const Instance *inst, ModelData *d);   /* 0: before a reset */

void serialize_state(const FmuState *state, unsigned char out[SERIALIZED_SIZE]);
/* 1 and *d if the bytes are a well-formed state of this model, else 0 and the reason; reads at most
 * size bytes and never more than SERIALIZED_SIZE. */
int deserialize_state(const unsigned char *bytes, size_t size, ModelData *d, char *why, size_t n);

#endif
