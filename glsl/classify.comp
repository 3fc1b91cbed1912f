#version 460
// Stage 2: BNN classification, four pixels per invocation. p(b|v) =
// Σ w_i act_i / (Σ act_i + c), the winner (smallest d²) and the active
// flag. Twin: src/reference/bnn.rs.
//
// With FLAG_PENDING it first applies the previous frame's weight update
// (eq. 9, src/reference/learn.rs), deferred to here so that the model is
// read once for both: learn.comp and replace.glsl leave it to this pass
// for every pixel not marked AUX_SKIP, and src is that frame's final p(b).
#extension GL_EXT_control_flow_attributes : require
#include "common.glsl"

// The slot loop over model buffer D (a constant), its slots below the
// bound (common.glsl `chunk_slots`).
#define CLASSIFY_BUFFER(D) { \
    ChunkSlots cs = chunk_slots(texels, D, bound); \
    for (uint i = cs.first; i < cs.end; ++i) { \
        int mi = chunk_texel(cs, i); \
        uvec4 pq = imageLoad(protos4_t[D], mi); \
        vec4 w0 = imageLoad(weights4_t[D], mi); \
        vec4 w = w0; \
        [[unroll]] for (int c = 0; c < 4; ++c) { \
            bool occ = (pq[c] & OCCUPIED) != 0u; \
            float wc = decayed_weight(w0[c], bt[c], decay[c], i == winner[c]); \
            w[c] = learns[c] && occ ? wc : w0[c]; \
        } \
        if (pending) { \
            weights_c[D].weights4[mi] = w; \
        } \
        [[unroll]] for (int c = 0; c < 4; ++c) { \
            bool occ = (pq[c] & OCCUPIED) != 0u; \
            ivec3 d = v[c] - unpack_rgb(pq[c]); \
            uint d2 = uint(d.x * d.x + d.y * d.y + d.z * d.z); \
            float a = occ ? exp(-float(d2) * inv_two_sigma2) : 0.0; \
            num[c] += w[c] * a; \
            den[c] += a; \
            best[c] = min(best[c], occ ? (d2 << 5) | i : 0xFFFFFFFFu); \
        } \
    } \
}

void main() {
    uint q = pixel_index(); // quad: pixels 4q .. 4q + 3
    if (q >= quads()) {
        return;
    }
    // Pixels past the frame (the last quad's tail) never learn, so they
    // have no prototype and classify as nothing.
    uint outside = quad_outside(q);
    uvec4 f = imageLoad(frame4_t, int(q));
    ivec3 v[4];
    [[unroll]] for (int c = 0; c < 4; ++c) {
        v[c] = unpack_rgb(f[c]);
    }
    bool pending = (pc.flags & FLAG_PENDING) != 0u;
    // The previous frame's p(b) and aux (read before this pass rewrites aux).
    vec4 pb = imageLoad(src4_t, int(q));
    uint auxw = load_aux4(q);
    vec4 bt;
    vec4 decay;
    uvec4 winner;
    bvec4 learns;
    [[unroll]] for (int c = 0; c < 4; ++c) {
        uint a = (auxw >> (8u * uint(c))) & 0xFFu;
        bt[c] = learning_rate(pb[c]);
        decay[c] = weight_decay(bt[c]);
        winner[c] = aux_winner(a);
        learns[c] = pending && (a & AUX_SKIP) == 0u && ((outside >> uint(c)) & 1u) == 0u;
    }
    vec4 num = vec4(0.0);
    vec4 den = vec4(0.0);
    // The winner and its d² as one key, d²·32 + slot (d² <= 3·255² < 2^18,
    // slot < 32): the least key has the least d², ties to the lowest slot,
    // as in the reference. One min instead of a compare and two selects,
    // and one value fewer that the slot loop carries.
    uvec4 best = uvec4(0xFFFFFFFFu);
    // Slots from slots_bound(q) on are empty for all four pixels.
    uint bound = slots_bound(q);
    // Push constants read before the loop, which LLVM would reload after
    // every store (common.glsl `slot_texels`).
    SlotTexels texels = slot_texels(q);
    float inv_two_sigma2 = pc.inv_two_sigma2;
    // The update in a loop of its own, stored before the classification
    // (one loop for both compiles to slower code on CPU drivers);
    // branch-free (selects, not ifs): on a CPU driver an if costs mask
    // bookkeeping on every value it assigns. Once per model buffer
    // (common.glsl `chunk_slots`).
    CLASSIFY_BUFFER(0u)
    if (SPLIT_MODEL) {
        CLASSIFY_BUFFER(1u) CLASSIFY_BUFFER(2u) CLASSIFY_BUFFER(3u) CLASSIFY_BUFFER(4u)
        CLASSIFY_BUFFER(5u) CLASSIFY_BUFFER(6u) CLASSIFY_BUFFER(7u)
    }
    if ((pc.flags & FLAG_UPDATE_ONLY) != 0u) {
        return;
    }
    stat4[q] = num / (den + pc.novelty);
    uint packed = 0u;
    [[unroll]] for (int c = 0; c < 4; ++c) {
        uint a = 0u;
        if (best[c] != 0xFFFFFFFFu) {
            a = AUX_HAS | (best[c] & AUX_INDEX) | ((best[c] >> 5) <= pc.active_dist2 ? AUX_ACTIVE : 0u);
        }
        packed |= a << (8u * uint(c));
    }
    aux4[q] = packed;
}
