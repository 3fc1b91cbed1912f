#version 460
// Stage 3 for devices without subgroup shuffles: shared memory only.
#define USE_SUBGROUP 0
#include "anneal.glsl"
