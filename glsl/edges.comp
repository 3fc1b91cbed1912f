#version 460
// Stage 1: Scharr-weighted Sobel per channel, edge flag E = (S >= threshold)
// packed one bit per pixel. Twin: src/reference/edges.rs.
#include "common.glsl"

ivec3 at(int x, int y) {
    int xc = clamp(x, 0, int(pc.width) - 1);
    int yc = clamp(y, 0, int(pc.height) - 1);
    return unpack_rgb(load_frame(uint(yc) * pc.width + uint(xc)));
}

void main() {
    uint p = pixel_index();
    if (p >= pc.npix) {
        return;
    }
    int x = int(p % pc.width);
    int y = int(p / pc.width);
    const int s[3] = int[3](3, 10, 3);
    ivec3 gx = ivec3(0);
    ivec3 gy = ivec3(0);
    for (int d = -1; d <= 1; ++d) {
        gx += s[d + 1] * (at(x + 1, y + d) - at(x - 1, y + d));
        gy += s[d + 1] * (at(x + d, y + 1) - at(x + d, y - 1));
    }
    ivec3 g2 = gx * gx + gy * gy;
    uint S = uint(g2.r) + uint(g2.g) + uint(g2.b);
    if (S >= pc.edge_threshold) {
        // The buffer is cleared before this dispatch; 32 pixels share a word.
        atomicOr(bits[p >> 5], 1u << (p & 31u));
    }
}
