#version 460
// Stage 2: BNN classification. p(b|v) = Σ w_i act_i / (Σ act_i + c), the
// winner (smallest d²) and the active flag. Twin: src/reference/bnn.rs.
#include "common.glsl"

void main() {
    uint p = pixel_index();
    if (p >= pc.npix) {
        return;
    }
    ivec3 v = unpack_rgb(load_frame(p));
    float num = 0.0;
    float den = 0.0;
    uint best = 0xFFFFFFFFu;
    uint best_d2 = 0xFFFFFFFFu;
    for (uint i = 0u; i < pc.k; ++i) {
        uint q = load_proto(model_index(i, p));
        if ((q & OCCUPIED) == 0u) {
            continue;
        }
        ivec3 d = v - unpack_rgb(q);
        uint d2 = uint(d.x * d.x + d.y * d.y + d.z * d.z);
        float a = exp(-float(d2) * pc.inv_two_sigma2);
        num += load_weight(model_index(i, p)) * a;
        den += a;
        if (d2 < best_d2) {
            best_d2 = d2;
            best = i;
        }
    }
    stat[p] = num / (den + pc.novelty);
    uint a = 0u;
    if (best != 0xFFFFFFFFu) {
        a = AUX_HAS | best | (best_d2 <= pc.active_dist2 ? AUX_ACTIVE : 0u);
    }
    aux[p] = uint8_t(a);
}
