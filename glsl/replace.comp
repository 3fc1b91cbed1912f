#version 460
// Stage 4, second part on a GPU: the quads learn.comp listed, learned
// whole here (glsl/replace.glsl), one invocation per listed quad at a
// time. Twin: src/reference/learn.rs `learn_pixel`. On a CPU device
// learn.comp does this part itself.
#extension GL_EXT_control_flow_attributes : require
#include "common.glsl"
#include "replace.glsl"

// A fixed grid walks the list (grid-stride), its length known only on the
// device: no dispatch sized from it, so no pass to size one.
void main() {
    uint stride = gl_NumWorkGroups.x * gl_NumWorkGroups.y * gl_NumWorkGroups.z * gl_WorkGroupSize.x;
    for (uint item = pixel_index(); item < replace_counts[0]; item += stride) {
        replace_quad(replace_list[item]);
    }
}
