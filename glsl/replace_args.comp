#version 460
// Between learn4.comp and replace4.comp: turns the count of listed quads
// into replace4.comp's indirect dispatch (workgroups of the same size,
// spread over y past 65535, the least maxComputeWorkGroupCount[0] a device
// may have, as the host does for direct dispatches) and zeroes the count
// for the next frame. One invocation does it all.
#include "common.glsl"

void main() {
    if (gl_GlobalInvocationID.x != 0u) {
        return;
    }
    uint n = replace_accum;
    uint groups = (n + gl_WorkGroupSize.x - 1u) / gl_WorkGroupSize.x;
    uint x = min(groups, 65535u);
    replace_groups[0] = x;
    replace_groups[1] = x == 0u ? 1u : (groups + x - 1u) / x;
    replace_groups[2] = 1u;
    replace_count = n;
    replace_accum = 0u;
}
