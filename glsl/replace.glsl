// Prototype replacement of one listed quad (src/reference/learn.rs
// `learn_pixel`): the weight update of each of its pixels (which the next
// frame's classify.comp then skips: AUX_SKIP), then replacement. A pixel
// that is not active and is allowed to replace takes the first empty slot,
// else the occupied slot of least key (w, or |w − 0.5| with FLAG_PAPER_EQ3;
// the first such slot on ties) over the weights as updated this frame,
// computed here as the reference computes them. Included by replace.comp
// (a GPU: a grid walks the frame's list) and learn.comp (a CPU device:
// each workgroup learns the quads it listed itself).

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
    for (uint i = 0u; i < bound; ++i) {
        int mi = slot_texel(texels, i);
        uvec4 pq = imageLoad(protos4_t, mi);
        vec4 w0 = imageLoad(weights4_t, mi);
        vec4 w = w0;
        [[unroll]] for (int c = 0; c < 4; ++c) {
            bool learns = ((known >> uint(c)) & 1u) == 0u;
            bool occ = (pq[c] & OCCUPIED) != 0u;
            float wc = decayed_weight(w0[c], bt[c], decay[c], i == winner[c]);
            bool upd = learns && occ;
            w[c] = upd ? wc : w0[c];
            empty[c] = learns && !occ && empty[c] == 0xFFFFFFFFu ? i : empty[c];
            float key = eq3 ? abs(wc - 0.5) : wc;
            bool better = upd && key < victim_key[c];
            victim_key[c] = better ? key : victim_key[c];
            victim[c] = better ? i : victim[c];
        }
        weights4[mi] = w;
    }
    uvec4 f = imageLoad(frame4_t, int(q));
    uint slots = imageLoad(slots_t, int(q)).r;
    uint slots_out = slots;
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
                protos[model_index(i, p0 + uint(c))] = (f[c] & 0x00FFFFFFu) | OCCUPIED;
                weights4[slot_texel(texels, i)][c] =
                    (pc.flags & FLAG_POSTERIOR) != 0u ? max(pc.w_new, pb[c]) : pc.w_new;
                uint shift = 8u * uint(c);
                uint n = (slots >> shift) & 0xFFu;
                slots_out = (slots_out & ~(0xFFu << shift)) | (max(n, i + 1u) << shift);
            }
        }
    }
    if (slots_out != slots) {
        slots4[q] = slots_out;
    }
    // Learned: the next frame's deferred update skips all four pixels.
    aux4[q] = auxw | (AUX_SKIP * 0x01010101u);
}
