#version 460
// Stage 3: spatial coherence by deterministic annealing, `pc.steps`
// damped-Jacobi steps per dispatch (temporal blocking), src -> dst. Twin:
// src/reference/anneal.rs.
//
// One source, two paths chosen by the TILES specialization constant
// (src/kernels.rs): the rows path (anneal_rows.glsl) for GPUs, workgroup
// rows exchanging neighbors through subgroup shuffles and shared memory,
// and the tiles path (anneal_tiles.glsl) for CPU devices, each invocation
// alone on a tile. Built twice (build.rs): with USE_SUBGROUP = 1 for
// devices with relative shuffles, USE_SUBGROUP = 0 for the rest and for
// the tiles path, which uses none.
#extension GL_EXT_control_flow_attributes : require
#if USE_SUBGROUP
#extension GL_KHR_shader_subgroup_shuffle_relative : require
#extension GL_KHR_shader_subgroup_basic : require
#endif
#include "common.glsl"

// Rows path: core rows per workgroup and the halo (steps per dispatch).
layout(constant_id = 1) const uint ROWS = 16u;
layout(constant_id = 2) const uint HALO = 4u;
// The tiles path instead of the rows path.
layout(constant_id = 3) const bool TILES = false;
// Tiles path: the width is a multiple of 4 (anneal_tiles.glsl).
layout(constant_id = 4) const bool WIDE = false;

#include "anneal_rows.glsl"
#include "anneal_tiles.glsl"

void main() {
    if (TILES) {
        anneal_tiles();
    } else {
        anneal_rows();
    }
}
