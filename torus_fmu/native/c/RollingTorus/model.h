/* RollingTorus: the model data of an instance (see model.c). */
#ifndef MODEL_H
#define MODEL_H

#include "stepper.h"

typedef struct {
    Stepper st;           /* CS integrator (plain data: part of the FMU state) */
    int ready;            /* the stepper holds an initialized state */
    int check_all;        /* wheel of unusual size: check the outputs of every step */
    int slipping;         /* validity monitor: inside an episode (no-slip fails) */
} ModelData;

typedef struct {
    Torus torus;          /* built from the parameters (profile tables) */
    int valid;            /* torus matches key */
    double key[N_MODEL_PARAMETERS];  /* the parameter values it was built from */
    char msg[512];        /* why the parameters are invalid */
} ModelCache;

#endif
