/* The plant's part of the FMU data (fmu_build/slaves/plant.py): its state and the stepper built from
 * the parameters. */
#ifndef BALLSCREW_PLANT_MODEL_H
#define BALLSCREW_PLANT_MODEL_H

#define MODEL_STATE_SIZE 4   /* theta [rad], omega [rad/s], p [rad], mode (-1, 0, 1) */
enum { S_THETA, S_OMEGA, S_P, S_MODE };

typedef struct { bs_plant plant; } ModelDerived;

#endif
