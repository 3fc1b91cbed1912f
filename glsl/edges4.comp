#version 460
// Stage 1 for widths that are a multiple of 4: the same function as
// edges.comp, one invocation per 32-pixel word of edge bits (eight
// four-pixel quads, a quad never crossing a row), so the word is stored
// whole instead of OR-ed bit by bit. Twin: src/reference/edges.rs.
//
// The word's quads and the quad on either side come in one four-texel
// load per quad and row (30 loads, not 9 per quad): a quad's left and right
// neighbors are the quads before and after it whenever they are in its row,
// and only then are their pixels used (at the image's edge the quad's own
// pixel replaces them, as the clamp of edges.comp does).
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
    // Quad wi·8 − 1 + n, n = 0 .. 9, is quad qx[n] of row y[n]: stepped
    // along from one division (llvmpipe divides lane by lane). Quad n = 0
    // is used only when it is in the row of quad 1, so at a row's start
    // any index will do.
    int qx[10];
    int y[10];
    y[1] = int(wi * 8u) / qw;
    qx[1] = int(wi * 8u) - y[1] * qw;
    qx[0] = max(qx[1] - 1, 0);
    y[0] = y[1];
    [[unroll]] for (int n = 2; n < 10; ++n) {
        bool wrap = qx[n - 1] == qw - 1;
        qx[n] = wrap ? 0 : qx[n - 1] + 1;
        y[n] = wrap ? y[n - 1] + 1 : y[n - 1];
    }
    // The 3-10-3 column sums V and the bottom − top differences D of every
    // pixel column of those quads (rows clamped to the image as in
    // edges.comp): gx = V(x + 1) − V(x − 1) and gy = 3 D(x − 1) + 10 D(x)
    // + 3 D(x + 1), the Sobel sums separated (exact in integers).
    ivec3 V[10][4];
    ivec3 D[10][4];
    [[unroll]] for (int n = 0; n < 10; ++n) {
        ivec3 v[3][4];
        [[unroll]] for (int d = 0; d < 3; ++d) {
            int yy = clamp(y[n] + d - 1, 0, h - 1);
            uvec4 t = imageLoad(frame4_t, yy * qw + qx[n]);
            [[unroll]] for (int c = 0; c < 4; ++c) {
                v[d][c] = unpack_rgb(t[c]);
            }
        }
        [[unroll]] for (int c = 0; c < 4; ++c) {
            V[n][c] = 3 * (v[0][c] + v[2][c]) + 10 * v[1][c];
            D[n][c] = v[2][c] - v[0][c];
        }
    }
    uint word = 0u;
    [[unroll]] for (int j = 0; j < 8; ++j) {
        int n = j + 1;
        // Quads past the frame (the last word) set no bits.
        bool in_frame = wi * 8u + uint(j) < nq;
        // Columns 4qx − 1 .. 4qx + 4 of the quad.
        bool first = qx[n] == 0;
        bool last = qx[n] == qw - 1;
        ivec3 Vc[6];
        ivec3 Dc[6];
        Vc[0] = first ? V[n][0] : V[n - 1][3];
        Dc[0] = first ? D[n][0] : D[n - 1][3];
        Vc[5] = last ? V[n][3] : V[n + 1][0];
        Dc[5] = last ? D[n][3] : D[n + 1][0];
        [[unroll]] for (int c = 0; c < 4; ++c) {
            Vc[c + 1] = V[n][c];
            Dc[c + 1] = D[n][c];
        }
        [[unroll]] for (int c = 0; c < 4; ++c) {
            ivec3 gx = Vc[c + 2] - Vc[c];
            ivec3 gy = 3 * (Dc[c] + Dc[c + 2]) + 10 * Dc[c + 1];
            ivec3 g2 = gx * gx + gy * gy;
            uint S = uint(g2.r) + uint(g2.g) + uint(g2.b);
            if (in_frame && S >= pc.edge_threshold) {
                word |= 1u << uint(4 * j + c);
            }
        }
    }
    bits[wi] = word;
}
