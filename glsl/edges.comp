#version 460
// Stage 1: Scharr-weighted Sobel per channel, edge flag E = (S >= threshold)
// packed one bit per pixel, one invocation per 32-pixel word of edge bits,
// stored whole. Twin: src/reference/edges.rs.
//
// Where the width is a multiple of 4 (a uniform branch) the word is eight
// quads that never cross a row: the word's quads and the quad on either
// side come in one four-texel load per quad and row (30 loads, not 9 per
// pixel); a quad's left and right neighbors are the quads before and after
// it whenever they are in its row, and only then are their pixels used (at
// the image's edge the quad's own pixel replaces them, as the clamp of the
// reference does). Other widths take each pixel's 3x3 window alone.
#extension GL_EXT_control_flow_attributes : require
#include "common.glsl"

const int SCHARR[3] = int[3](3, 10, 3);

ivec3 at(int x, int y) {
    int xc = clamp(x, 0, int(pc.width) - 1);
    int yc = clamp(y, 0, int(pc.height) - 1);
    return unpack_rgb(load_frame(uint(yc) * pc.width + uint(xc)));
}

// The word of pixels 32 wi .. 32 wi + 31, any width.
uint word_any_width(uint wi) {
    uint word = 0u;
    for (uint j = 0u; j < 32u; ++j) {
        uint p = wi * 32u + j;
        if (p >= pc.npix) {
            break;
        }
        int x = int(p % pc.width);
        int y = int(p / pc.width);
        ivec3 gx = ivec3(0);
        ivec3 gy = ivec3(0);
        for (int d = -1; d <= 1; ++d) {
            gx += SCHARR[d + 1] * (at(x + 1, y + d) - at(x - 1, y + d));
            gy += SCHARR[d + 1] * (at(x + d, y + 1) - at(x + d, y - 1));
        }
        ivec3 g2 = gx * gx + gy * gy;
        uint S = uint(g2.r) + uint(g2.g) + uint(g2.b);
        word |= S >= pc.edge_threshold ? 1u << j : 0u;
    }
    return word;
}

void main() {
    uint wi = pixel_index();
    if (wi >= (pc.npix + 31u) >> 5) {
        return;
    }
    if (pc.width % 4u != 0u) {
        bits[wi] = word_any_width(wi);
        return;
    }
    uint nq = pc.npix >> 2;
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
    // the reference): gx = V(x + 1) − V(x − 1) and gy = 3 D(x − 1) + 10 D(x)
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
