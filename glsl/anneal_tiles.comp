#version 460
// Stage 3 for CPU devices (lavapipe): up to TILE_STEPS annealing steps per
// dispatch, each invocation alone on a TILE x TILE tile of its own. Twin:
// src/reference/anneal.rs.
//
// The invocation loads the tile and a TILE_STEPS-pixel apron into registers
// and steps them with no shared memory, barrier or subgroup operation: on a
// CPU driver the SIMD lanes are invocations, so lanes working on separate
// tiles run the same straight-line code, and every neighbor access has a
// constant index. Step t updates only cells at least t + 1 from the block's
// border, which are exact (their neighbors were exact after step t - 1);
// after n <= TILE_STEPS steps the tile itself is, and only it is written.
#extension GL_EXT_control_flow_attributes : require
#include "common.glsl"

// Macros, not constants, so that the step list below can be cut to length.
#define TILE 8
#define TILE_STEPS 4
const int B = TILE + 2 * TILE_STEPS; // block side (at most 32: one word of flags)

void main() {
    uint g = pixel_index();
    uint tiles_x = (pc.width + uint(TILE) - 1u) / uint(TILE);
    uint tiles_y = (pc.height + uint(TILE) - 1u) / uint(TILE);
    if (g >= tiles_x * tiles_y) {
        return;
    }
    int x0 = int(g % tiles_x) * TILE - TILE_STEPS;
    int y0 = int(g / tiles_x) * TILE - TILE_STEPS;
    int w = int(pc.width);
    int h = int(pc.height);
    int words = int((pc.npix + 31u) >> 5);

    // Per block row, bit c: pixel (x0 + c, y) is in the image / an edge /
    // known. Bits are over the linear pixel index, so a block row's flags
    // are the 64-bit window of two words starting at its first pixel.
    uint cols_in = 0u;
    [[unroll]] for (int c = 0; c < B; ++c) {
        if (x0 + c >= 0 && x0 + c < w) {
            cols_in |= 1u << uint(c);
        }
    }
    uint inside[B];
    uint edge[B];
    uint known[B];
    float a[B][B];
    float st[B][B];
    [[unroll]] for (int r = 0; r < B; ++r) {
        int y = y0 + r;
        bool row_in = y >= 0 && y < h;
        inside[r] = row_in ? cols_in : 0u;
        uint e0 = 0u, e1 = 0u, m0 = 0u, m1 = 0u;
        int first = y * w + x0;
        int wi = first >> 5; // floor division: arithmetic shift
        uint off = uint(first & 31);
        if (row_in && wi >= 0) {
            e0 = load_bits(uint(wi));
            m0 = load_mask(uint(wi));
        }
        if (row_in && wi + 1 < words) {
            e1 = load_bits(uint(wi + 1));
            m1 = load_mask(uint(wi + 1));
        }
        // (e1 << 32 - off) would be undefined for off = 0.
        edge[r] = off == 0u ? e0 : (e0 >> off) | (e1 << (32u - off));
        known[r] = off == 0u ? m0 : (m0 >> off) | (m1 << (32u - off));
        [[unroll]] for (int c = 0; c < B; ++c) {
            a[r][c] = 0.0;
            st[r][c] = 0.0;
            if (((inside[r] >> uint(c)) & 1u) != 0u) {
                uint p = uint(first + c);
                a[r][c] = load_src(p);
                st[r][c] = load_stat(p);
            }
        }
    }

    // Every cell that is ever updated gets the coefficients of its local
    // minimizer s* = a + Σ coupled b·s(m) (src/reference/anneal.rs):
    // one division per cell and dispatch, none per step. A neighbor is
    // coupled if inside, not separated by an edge (both edge pixels) and
    // not known; an uncoupled one gets coefficient 0.
    float ca[B][B];
    float cl[B][B];
    float cr[B][B];
    float cu[B][B];
    float cd[B][B];
    [[unroll]] for (int r = 1; r < B - 1; ++r) {
        [[unroll]] for (int c = 1; c < B - 1; ++c) {
            bool ep = ((edge[r] >> uint(c)) & 1u) != 0u;
            bool k[4];
            int nr[4] = int[4](r, r, r - 1, r + 1);
            int nc[4] = int[4](c - 1, c + 1, c, c);
            uint cnt = 0u;
            [[unroll]] for (int n = 0; n < 4; ++n) {
                uint bit = 1u << uint(nc[n]);
                k[n] = (inside[nr[n]] & bit) != 0u
                    && !(ep && (edge[nr[n]] & bit) != 0u)
                    && (known[nr[n]] & bit) == 0u;
                cnt += k[n] ? 1u : 0u;
            }
            float den = pc.w_stat + pc.w_spat * float(cnt);
            float bn = pc.w_spat / den;
            ca[r][c] = pc.w_stat * st[r][c] / den;
            cl[r][c] = k[0] ? bn : 0.0;
            cr[r][c] = k[1] ? bn : 0.0;
            cu[r][c] = k[2] ? bn : 0.0;
            cd[r][c] = k[3] ? bn : 0.0;
        }
    }

// One step from array S to array D on the cells of ring >= T + 1.
#define STEP(S, D, T)                                                          \
    {                                                                          \
        float temp = pc.temperature * (float(pc.k_max - (pc.step0 + uint(T))) * pc.inv_k_max); \
        [[unroll]] for (int r = T + 1; r < B - 1 - T; ++r) {                   \
            [[unroll]] for (int c = T + 1; c < B - 1 - T; ++c) {               \
                /* Order left, right, up, down, as in the reference. */       \
                float star = ca[r][c] + cl[r][c] * S[r][c - 1]                 \
                    + cr[r][c] * S[r][c + 1] + cu[r][c] * S[r - 1][c]          \
                    + cd[r][c] * S[r + 1][c];                                  \
                float s = S[r][c];                                             \
                D[r][c] = clamp(s + temp * (star - s), 0.0, 1.0);              \
            }                                                                  \
        }                                                                      \
    }

    // Written out (not a loop) so that each step's bounds are constants and
    // the compiler unrolls it into straight-line code on registers; the
    // shrinking bounds skip the cells that could no longer reach the tile.
    float b[B][B] = a;
    if (pc.steps > 0u) STEP(a, b, 0)
#if TILE_STEPS > 1
    if (pc.steps > 1u) STEP(b, a, 1)
#endif
#if TILE_STEPS > 2
    if (pc.steps > 2u) STEP(a, b, 2)
#endif
#if TILE_STEPS > 3
    if (pc.steps > 3u) STEP(b, a, 3)
#endif
#if TILE_STEPS > 4
#error "write out more steps"
#endif
    bool odd = (pc.steps & 1u) != 0u;

    [[unroll]] for (int r = TILE_STEPS; r < TILE_STEPS + TILE; ++r) {
        [[unroll]] for (int c = TILE_STEPS; c < TILE_STEPS + TILE; ++c) {
            if (((inside[r] >> uint(c)) & 1u) != 0u) {
                dst[uint((y0 + r) * w + x0 + c)] = odd ? b[r][c] : a[r][c];
            }
        }
    }
}
