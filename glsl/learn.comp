#version 460
// Stage 4: conditional (eq. 9) or traditional (eq. 2) learning, four pixels
// per invocation, with replace.glsl and the deferred update in
// classify.comp. Reads the final annealed p(b) from `src` and writes the
// output p(obstacle) = 1 − p(b), calibrated, into `dst` (the state buffer
// annealing no longer needs, or a direct frame's readback buffer). Twin:
// src/reference/learn.rs.
//
// This pass writes the output, marks in aux the pixels the deferred weight
// update skips (AUX_SKIP: known pixels and those past the frame) and
// appends the quads with a pixel that replaces a prototype (not active,
// allowed to replace: a few percent of the quads once the model has
// formed) to a list; those quads are learned whole (replace.glsl), on a
// GPU by replace.comp, on a CPU device by this pass itself (below). Every
// other pixel's weights are updated by the next frame's classify.comp,
// which reads the model anyway (or by a flush, src/stream/mod.rs
// `Stream::apply_deferred`).
//
// On a CPU device (RUN > 0) a few SIMD groups walk the frame in runs of RUN
// quads instead of one invocation per quad (a handful of workgroups per
// thread instead of thousands, docs/algorithm.md §1 "Dispatch"); each
// workgroup then learns the quads it listed itself, after a workgroup
// barrier, so replace.comp's dispatch is not needed.
#extension GL_EXT_control_flow_attributes : require
#include "common.glsl"
#include "replace.glsl"

// Quads per run (0: one invocation per quad, the GPU's grid) and the SIMD
// width the runs are walked in (the device's subgroup size).
layout(constant_id = 1) const uint RUN = 0u;
layout(constant_id = 2) const uint LANES = 8u;

const float CALIB_CLIP = 1e-4;

// Learns quad q (pixels 4q .. 4q + 3), listing it from entry `base` on,
// counted in count `list`.
void learn_quad(uint q, uint list, uint base) {
    if (q >= quads()) {
        return;
    }
    uint p0 = q << 2;
    // The four mask bits share a word (4q .. 4q + 3 never cross a multiple
    // of 32); pixels past the frame count as known.
    uint known = ((load_mask_if_any(p0 >> 5) >> (p0 & 31u)) & 0xFu) | quad_outside(q);
    vec4 pb = imageLoad(src4_t, int(q));
    uint auxw = load_aux4(q);
    bool conditional = (pc.flags & FLAG_CONDITIONAL) != 0u;

    vec4 po = vec4(1.0) - pb;
    if ((pc.flags & FLAG_CALIBRATE) != 0u) {
        vec4 z4 = clamp(po, CALIB_CLIP, 1.0 - CALIB_CLIP);
        vec4 z = pc.calibration_a * log(z4 / (1.0 - z4)) + pc.calibration_b;
        po = 1.0 / (1.0 + exp(-z));
    }
    [[unroll]] for (int c = 0; c < 4; ++c) {
        if (((known >> uint(c)) & 1u) != 0u) {
            po[c] = KNOWN;
        }
    }
    dst4[q] = po;

    uint replaces = 0u;
    uint skip = 0u;
    [[unroll]] for (int c = 0; c < 4; ++c) {
        uint a = (auxw >> (8u * uint(c))) & 0xFFu;
        bool is_active = (a & AUX_ACTIVE) != 0u;
        bool allowed = !conditional || pb[c] > pc.theta_replace;
        bool learns = ((known >> uint(c)) & 1u) == 0u;
        replaces |= learns && !is_active && allowed ? 1u << uint(c) : 0u;
        skip |= learns ? 0u : AUX_SKIP << (8u * uint(c));
    }
    // Only known pixels change aux: a store no lane makes costs a CPU
    // driver's store loop its mask tests alone.
    if (skip != 0u) {
        aux4[q] = auxw | skip;
    }
    if (replaces != 0u) {
        replace_list[base + atomicAdd(replace_counts[list], 1u)] = q;
    }
}

// RUN > 0: workgroup w of W takes a contiguous share of the runs of RUN
// quads, ceil(runs / W) of them; its SIMD group g of G takes the share's
// runs g, g + G, g + 2G, …, LANES quads at a time, so that each SIMD group
// reads and writes one forward stream per buffer. The workgroup lists its
// replacing quads from its share's first quad on (a share holds at most
// that many), then, after the barrier, learns them, an invocation a quad
// at a time. The host sizes the grid so that no SIMD group's loop passes,
// the walk's and the list's together, reach llvmpipe's limit
// (src/kernels.rs `learn_groups`).
void main() {
    if (RUN == 0u) {
        learn_quad(pixel_index(), 0u, 0u);
        return;
    }
    uint w = gl_WorkGroupID.x; // the grid is [W, 1, 1]
    uint local = gl_LocalInvocationIndex;
    uint lane = local % LANES;
    uint simd_groups = gl_WorkGroupSize.x / LANES;
    uint runs = (quads() + RUN - 1u) / RUN;
    uint share = (runs + gl_NumWorkGroups.x - 1u) / gl_NumWorkGroups.x;
    uint first = w * share;
    uint end = min(first + share, runs);
    uint base = first * RUN;
    for (uint r = first + local / LANES; r < end; r += simd_groups) {
        for (uint j = lane; j < RUN; j += LANES) {
            learn_quad(r * RUN + j, w, base);
        }
    }
    // The list and its count, and aux, as this workgroup wrote them.
    memoryBarrier();
    barrier();
    uint listed = replace_counts[w];
    for (uint item = local; item < listed; item += gl_WorkGroupSize.x) {
        replace_quad(replace_list[base + item]);
    }
}
