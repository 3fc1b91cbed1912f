#version 460
// Stage 4: conditional (eq. 9) or traditional (eq. 2) learning and prototype
// replacement. Reads the final annealed p(b) from `src` and writes the
// output p(obstacle) = 1 - p(b), calibrated, into `dst`, the state buffer annealing no
// longer needs (direct frames: the slot's readback buffer, set 3). Twin:
// src/reference/learn.rs.
#include "common.glsl"

// Clip of the calibration's logit (src/reference/learn.rs CALIB_CLIP).
const float CALIB_CLIP = 1e-4;

void main() {
    uint p = pixel_index();
    if (p >= pc.npix) {
        return;
    }
    if (is_known(p)) {
        // Known pixels (the robot) neither learn nor report a probability.
        dst[p] = KNOWN;
        return;
    }
    float pb = load_src(p);
    float po = 1.0 - pb;
    if ((pc.flags & FLAG_CALIBRATE) != 0u) {
        // p(obstacle) = sigmoid(a logit(p) + b), p clipped off 0 and 1.
        float q = clamp(po, CALIB_CLIP, 1.0 - CALIB_CLIP);
        float z = pc.calibration_a * log(q / (1.0 - q)) + pc.calibration_b;
        po = 1.0 / (1.0 + exp(-z));
    }
    dst[p] = po;
    uint a = load_aux(p);
    bool conditional = (pc.flags & FLAG_CONDITIONAL) != 0u;
    bool eq3 = (pc.flags & FLAG_PAPER_EQ3) != 0u;
    float bt = learning_rate(pb);
    uint winner = aux_winner(a);
    uint empty = 0xFFFFFFFFu;
    uint victim = 0xFFFFFFFFu;
    float victim_key = uintBitsToFloat(0x7F800000u); // +inf
    for (uint i = 0u; i < pc.k; ++i) {
        uint j = model_index(i, p);
        if ((load_proto(j) & OCCUPIED) == 0u) {
            if (empty == 0xFFFFFFFFu) {
                empty = i;
            }
            continue;
        }
        float w = updated_weight(load_weight(j), bt, i == winner);
        weights[j] = w;
        float key = eq3 ? abs(w - 0.5) : w;
        if (key < victim_key) {
            victim_key = key;
            victim = i;
        }
    }
    bool is_active = (a & AUX_ACTIVE) != 0u;
    bool allowed = !conditional || pb > pc.theta_replace;
    if (!is_active && allowed) {
        uint i = empty != 0xFFFFFFFFu ? empty : victim;
        if (i != 0xFFFFFFFFu) {
            uint j = model_index(i, p);
            protos[j] = (load_frame(p) & 0x00FFFFFFu) | OCCUPIED;
            weights[j] = (pc.flags & FLAG_POSTERIOR) != 0u ? max(pc.w_new, pb) : pc.w_new;
        }
    }
}
