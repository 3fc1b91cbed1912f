#version 460
// Stage 1 for widths that are a multiple of 4: the same function as
// edges.comp, one invocation per 32-pixel word of edge bits (eight
// four-pixel quads, a quad never crossing a row), so the word is stored
// whole instead of OR-ed bit by bit, and the 3 x 6 window of each quad
// comes in nine four-texel loads. Twin: src/reference/edges.rs.
#extension GL_EXT_control_flow_attributes : require
#define QUAD
#include "common.glsl"

void main() {
    uint wi = pixel_index();
    uint nq = pc.npix >> 2;
    if (wi >= (nq + 7u) >> 3) {
        return;
    }
    int w = int(pc.width);
    int h = int(pc.height);
    int qw = w >> 2; // quads per row
    const int s[3] = int[3](3, 10, 3);
    uint word = 0u;
    [[unroll]] for (int j = 0; j < 8; ++j) {
        uint q = wi * 8u + uint(j);
        if (q < nq) {
            int qx = int(q) % qw;
            int y = int(q) / qw;
            // Columns 4qx - 1 .. 4qx + 4 of rows y - 1, y, y + 1, clamped to
            // the image as in edges.comp.
            ivec3 v[3][6];
            [[unroll]] for (int d = 0; d < 3; ++d) {
                int yy = clamp(y + d - 1, 0, h - 1);
                int row = yy * qw;
                uvec4 cur = imageLoad(frame4_t, row + qx);
                uvec4 prev = imageLoad(frame4_t, row + max(qx - 1, 0));
                uvec4 next = imageLoad(frame4_t, row + min(qx + 1, qw - 1));
                v[d][0] = unpack_rgb(qx == 0 ? cur[0] : prev[3]);
                v[d][5] = unpack_rgb(qx == qw - 1 ? cur[3] : next[0]);
                [[unroll]] for (int c = 0; c < 4; ++c) {
                    v[d][c + 1] = unpack_rgb(cur[c]);
                }
            }
            [[unroll]] for (int c = 0; c < 4; ++c) {
                ivec3 gx = ivec3(0);
                ivec3 gy = ivec3(0);
                [[unroll]] for (int d = 0; d < 3; ++d) {
                    gx += s[d] * (v[d][c + 2] - v[d][c]);
                    gy += s[d] * (v[2][c + d] - v[0][c + d]);
                }
                ivec3 g2 = gx * gx + gy * gy;
                uint S = uint(g2.r) + uint(g2.g) + uint(g2.b);
                if (S >= pc.edge_threshold) {
                    word |= 1u << uint(4 * j + c);
                }
            }
        }
    }
    bits[wi] = word;
}
