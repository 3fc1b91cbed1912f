// Prototype replacement of one listed quad (src/reference/learn.rs
// `learn_pixel`): the weight update of each of its pixels (which the next
// frame's classify.comp then skips: AUX_SKIP), then replacement. A pixel
// that is not active and is allowed to replace takes the first empty slot,
// else the occupied slot of least key (w, or |w − 0.5| with FLAG_PAPER_EQ3;
// the first such slot on ties) over the weights as updated this frame,
// computed here as the reference computes them. Included by replace.comp
// (a GPU: a grid walks the frame's list) and learn.comp (a CPU device:
// each workgroup learns the quads it listed itself).

// The slot loop over model buffer D (a constant), its slots below the
// bound (common.glsl `chunk_slots`), and the replacements into it.
#define REPLACE_SLOTS(D) { \
    ChunkSlots cs = chunk_slots(texels, D, bound); \
    for (uint i = cs.first; i < cs.end; ++i) { \
        int mi = chunk_texel(cs, i); \
        uvec4 pq = imageLoad(protos4_t[D], mi); \
        vec4 w0 = imageLoad(weights4_t[D], mi); \
        vec4 w = w0; \
        [[unroll]] for (int c = 0; c < 4; ++c) { \
            bool learns = ((known >> uint(c)) & 1u) == 0u; \
            bool occ = (pq[c] & OCCUPIED) != 0u; \
            float wc = decayed_weight(w0[c], bt[c], decay[c], i == winner[c]); \
            bool upd = learns && occ; \
            w[c] = upd ? wc : w0[c]; \
            empty[c] = learns && !occ && empty[c] == 0xFFFFFFFFu ? i : empty[c]; \
            float key = eq3 ? abs(wc - 0.5) : wc; \
            bool better = upd && key < victim_key[c]; \
            victim_key[c] = better ? key : victim_key[c]; \
            victim[c] = better ? i : victim[c]; \
        } \
        weights_c[D].weights4[mi] = w; \
    } \
}
#define REPLACE_STORE(D) { \
    [[unroll]] for (int c = 0; c < 4; ++c) { \
        uint i = target[c]; \
        if (i != 0xFFFFFFFFu && model_buffer(model_group(i)) == D) { \
            protos_c[D].protos[model_index(i, p0 + uint(c))] = (f[c] & 0x00FFFFFFu) | OCCUPIED; \
            weights_c[D].weights4[slot_texel(texels, i)][c] = w_new[c]; \
        } \
    } \
}

// Learns quad q (pixels 4q .. 4q + 3) whole.
void replace_quad(uint q) {
    uint p0 = q << 2;
    uint known = ((load_mask_if_any(p0 >> 5) >> (p0 & 31u)) & 0xFu) | quad_outside(q);
    vec4 pb = imageLoad(src4_t, int(q));
    uint auxw = load_aux4(q);
    bool conditional = (pc.flags & FLAG_CONDITIONAL) != 0u;
    bool eq3 = (pc.flags & FLAG_PAPER_EQ3) != 0u;
    vec4 bt;
    vec4 decay;
    uvec4 winner;
    [[unroll]] for (int c = 0; c < 4; ++c) {
        bt[c] = learning_rate(pb[c]);
        decay[c] = weight_decay(bt[c]);
        winner[c] = aux_winner((auxw >> (8u * uint(c))) & 0xFFu);
    }

    uvec4 empty = uvec4(0xFFFFFFFFu);
    uvec4 victim = uvec4(0xFFFFFFFFu);
    vec4 victim_key = vec4(uintBitsToFloat(0x7F800000u)); // +inf
    // Slots from slots_bound(q) on are empty for all four pixels.
    uint bound = slots_bound(q);
    SlotTexels texels = slot_texels(q);
    REPLACE_SLOTS(0u)
    if (SPLIT_MODEL) {
        REPLACE_SLOTS(1u) REPLACE_SLOTS(2u) REPLACE_SLOTS(3u) REPLACE_SLOTS(4u)
        REPLACE_SLOTS(5u) REPLACE_SLOTS(6u) REPLACE_SLOTS(7u)
    }
    uvec4 f = imageLoad(frame4_t, int(q));
    uint slots = imageLoad(slots_t, int(q)).r;
    uint slots_out = slots;
    // The slot each pixel replaces (none: ~0) and its new weight, stored
    // below, buffer by buffer.
    uvec4 target = uvec4(0xFFFFFFFFu);
    vec4 w_new = vec4(0.0);
    [[unroll]] for (int c = 0; c < 4; ++c) {
        // No empty slot below the pixel's count: the count itself is the
        // first empty slot, if there is one.
        uint n = (slots >> (8u * uint(c))) & 0xFFu;
        empty[c] = empty[c] == 0xFFFFFFFFu && n < pc.k ? n : empty[c];
        uint a = (auxw >> (8u * uint(c))) & 0xFFu;
        bool is_active = (a & AUX_ACTIVE) != 0u;
        bool allowed = !conditional || pb[c] > pc.theta_replace;
        bool learns = ((known >> uint(c)) & 1u) == 0u;
        if (learns && !is_active && allowed) {
            uint i = empty[c] != 0xFFFFFFFFu ? empty[c] : victim[c];
            if (i != 0xFFFFFFFFu) {
                target[c] = i;
                w_new[c] = (pc.flags & FLAG_POSTERIOR) != 0u ? max(pc.w_new, pb[c]) : pc.w_new;
                uint shift = 8u * uint(c);
                uint n = (slots >> shift) & 0xFFu;
                slots_out = (slots_out & ~(0xFFu << shift)) | (max(n, i + 1u) << shift);
            }
        }
    }
    // The replacements, stored buffer by buffer (constant indices).
    REPLACE_STORE(0u)
    if (SPLIT_MODEL) {
        REPLACE_STORE(1u) REPLACE_STORE(2u) REPLACE_STORE(3u) REPLACE_STORE(4u)
        REPLACE_STORE(5u) REPLACE_STORE(6u) REPLACE_STORE(7u)
    }
    if (slots_out != slots) {
        slots4[q] = slots_out;
    }
    // Learned: the next frame's deferred update skips all four pixels.
    aux4[q] = auxw | (AUX_SKIP * 0x01010101u);
}
