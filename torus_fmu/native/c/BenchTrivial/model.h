/* BenchTrivial: the benchmark's floor, no model data. */
#ifndef MODEL_H
#define MODEL_H

typedef struct {
    int unused;
} ModelData;

typedef struct {
    int unused;
} ModelCache;

#endif
