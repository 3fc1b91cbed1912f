#version 460
// Stage 4, four pixels per invocation (pixel count a multiple of 4): with
// replace4.comp, the same function as learn.comp, per pixel, with the
// loads of four pixels and the weight and output stores merged into one.
// Twin: src/reference/learn.rs.
//
// This pass updates the weights and writes the output; a quad with a pixel
// that replaces a prototype (not active, allowed to replace: a few percent
// of the quads once the model has formed) is appended to a list, and
// replace4.comp picks the slot and stores the prototype for those alone.
// On lavapipe both sides of an if run, so the victim search and the
// replacement stores cost every quad when done here (docs/performance.md).
#extension GL_EXT_control_flow_attributes : require
#define QUAD
#include "common.glsl"

const float CALIB_CLIP = 1e-4;

void main() {
    uint q = pixel_index(); // quad: pixels 4q .. 4q + 3
    uint nq = pc.npix >> 2;
    if (q >= nq) {
        return;
    }
    uint p0 = q << 2;
    // The four mask bits share a word (4q .. 4q + 3 never cross a multiple of 32).
    uint known = (load_mask(p0 >> 5) >> (p0 & 31u)) & 0xFu;
    vec4 pb = imageLoad(src4_t, int(q));
    uint auxw = load_aux4(q);
    bool conditional = (pc.flags & FLAG_CONDITIONAL) != 0u;
    bool eq3 = (pc.flags & FLAG_PAPER_EQ3) != 0u;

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

    // `precise`: no fused multiply-add, bit-identical to the reference.
    precise vec4 bt;
    precise vec4 decay;
    uvec4 winner;
    [[unroll]] for (int c = 0; c < 4; ++c) {
        bt[c] = conditional ? pc.beta * pb[c] : pc.beta;
        decay[c] = 1.0 - bt[c] * pc.inv_k;
        uint a = (auxw >> (8u * uint(c))) & 0xFFu;
        winner[c] = (a & AUX_HAS) != 0u ? (a & AUX_INDEX) : 0xFFFFFFFFu;
    }
    // Slots from slots_bound(q) on are empty for all four pixels.
    uint bound = slots_bound(q);
    for (uint i = 0u; i < bound; ++i) {
        uvec4 pq = imageLoad(protos4_t, model_index4(i, q));
        vec4 w0 = imageLoad(weights4_t, model_index4(i, q));
        precise vec4 w = w0;
        // Branch-free (selects, not ifs): on lavapipe an if costs mask
        // bookkeeping on every value it assigns.
        [[unroll]] for (int c = 0; c < 4; ++c) {
            bool learns = ((known >> uint(c)) & 1u) == 0u;
            bool occ = (pq[c] & OCCUPIED) != 0u;
            float bonus = i == winner[c] ? bt[c] : 0.0;
            precise float wc = clamp(decay[c] * w0[c] + bonus, 0.0, 1.0);
            bool upd = learns && occ;
            w[c] = upd ? wc : w0[c];
        }
        weights4[model_index4(i, q)] = w;
    }
    uint replaces = 0u;
    [[unroll]] for (int c = 0; c < 4; ++c) {
        uint a = (auxw >> (8u * uint(c))) & 0xFFu;
        bool is_active = (a & AUX_ACTIVE) != 0u;
        bool allowed = !conditional || pb[c] > pc.theta_replace;
        bool learns = ((known >> uint(c)) & 1u) == 0u;
        replaces |= learns && !is_active && allowed ? 1u << uint(c) : 0u;
    }
    if (replaces != 0u) {
        replace_list[atomicAdd(replace_accum, 1u)] = q;
    }
}
