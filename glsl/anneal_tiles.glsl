// The tiles path of anneal.comp (CPU devices such as lavapipe): up to
// STEPS annealing steps per dispatch, each invocation alone on a tile of
// TILE_W x pc.tile_rows pixels, streamed row by row. Twin:
// src/reference/anneal.rs.
//
// The invocation walks down the tile's block (the tile and a STEPS-pixel
// apron on every side) one row at a time. Loading block row r completes
// level 0 (the dispatch's input) of row r, which lets it compute level 1
// (one step) of row r - 1, level 2 of row r - 2, and so on to level STEPS of
// row r - STEPS, which is final and stored if it is a tile row. Each level
// keeps only its last rows (three are needed, four kept), and the
// minimizer coefficients only the STEPS rows still to be stepped, so the
// working set is a few rows (about 960 floats a lane, 30 KB per 8-lane
// SIMD group on lavapipe at TILE_W = 16).
// Level t is exact on block columns [t, BW - t), as every neighbor it read
// was exact; after STEPS levels the tile's TILE_W middle columns are.
//
// There is no shared memory, barrier or subgroup operation: on a CPU
// driver the SIMD lanes are invocations, so lanes on separate tiles run the
// same straight-line code. The row loop is unrolled by 4, the number of
// slots of every row window (slot = row mod 4), so that every array index
// is a constant and the arrays live in registers (or whole-vector spill
// slots), not in indexed memory. Four slots for the state too (three
// would do) keep the unrolled body at a third of the 12 rows that mod-3
// state slots would need: the kernel is bound by fetching its own
// instructions as much as by arithmetic.

// WIDE (the image width a multiple of 4, src/kernels.rs): block rows start
// on a multiple of 4 pixels, so the loads and stores go four pixels per
// instruction through the four-texel views; each group of four columns is
// wholly inside or outside the image.

#define STEPS 4
// 16 columns (a 24-column block).
#define TILE_W 16
const int BW = TILE_W + 2 * STEPS; // block width (at most 32: one word of flags)
#if STEPS != 4 || (TILE_W % 4) != 0
#error "the slot arithmetic below assumes 4 steps, and 4-column groups"
#endif


void anneal_tiles() {
    uint g = pixel_index();
    uint tiles_x = (pc.width + uint(TILE_W) - 1u) / uint(TILE_W);
    // The tile height, a multiple of 4 (the row loop's unroll), is chosen
    // per frame size on the host (src/kernels.rs `tile_rows`).
    int tile_h = int(pc.tile_rows);
    int rows = tile_h + 2 * STEPS;
    uint tiles_y = (pc.height + pc.tile_rows - 1u) / pc.tile_rows;
    if (g >= tiles_x * tiles_y) {
        return;
    }
    int x0 = int(g % tiles_x) * TILE_W - STEPS;
    int y0 = int(g / tiles_x) * tile_h - STEPS;
    int w = int(pc.width);
    int h = int(pc.height);
    int words = int((pc.npix + 31u) >> 5);

    // Bit c: block column c is in the image.
    uint cols_in = 0u;
    [[unroll]] for (int c = 0; c < BW; ++c) {
        if (x0 + c >= 0 && x0 + c < w) {
            cols_in |= 1u << uint(c);
        }
    }
    // Temperature of each level; 0 for a level past this dispatch's steps
    // (s + 0·(s* − s) = s exactly: the level passes its input through).
    float temp[STEPS];
    [[unroll]] for (int t = 0; t < STEPS; ++t) {
        temp[t] = uint(t) < pc.steps
            ? pc.temperature * (float(pc.k_max - (pc.step0 + uint(t))) * pc.inv_k_max)
            : 0.0;
    }

    // b = w_spat/D and w_stat/D for each count of coupled neighbors, D =
    // w_stat + w_spat·count: a = stat·(w_stat/D), one rounding away from
    // the reference's w_stat·stat/D (within the tests' 2e-5).
    float bn_of[5];
    float ws_of[5];
    [[unroll]] for (int n = 0; n < 5; ++n) {
        float den = pc.w_stat + pc.w_spat * float(n);
        bn_of[n] = pc.w_spat / den;
        ws_of[n] = pc.w_stat / den;
    }

    // Level t's last four rows, slot = row mod 4 (L[0]: the input).
    float L[STEPS][4][BW];
    // Row flags (bit c: column c) and p(b|v), slot = row mod 4.
    uint inside[4];
    uint edge[4];
    uint known[4];
    float st[4][BW];
    // Minimizer coefficients s* = a + Σ coupled b·s(m) of the rows still to
    // be stepped, slot = row mod 4 (src/reference/anneal.rs).
    float ca[4][BW];
    float cl[4][BW];
    float cr[4][BW];
    float cu[4][BW];
    float cd[4][BW];
    [[unroll]] for (int i = 0; i < 4; ++i) {
        inside[i] = 0u;
        edge[i] = 0u;
        known[i] = 0u;
        [[unroll]] for (int c = 0; c < BW; ++c) {
            st[i][c] = 0.0;
            [[unroll]] for (int t = 0; t < STEPS; ++t) {
                L[t][i][c] = 0.0;
            }
        }
    }
    [[unroll]] for (int i = 0; i < 4; ++i) {
        [[unroll]] for (int c = 0; c < BW; ++c) {
            ca[i][c] = 0.0;
            cl[i][c] = 0.0;
            cr[i][c] = 0.0;
            cu[i][c] = 0.0;
            cd[i][c] = 0.0;
        }
    }


// Block row R0 + K, with B = its slot, row mod 4 (a literal, so every
// index below is constant).
#define ROW(K, B)                                                              \
    {                                                                          \
        int r = R0 + K;                                                        \
        int y = y0 + r;                                                        \
        bool row_in = y >= 0 && y < h;                                         \
        inside[B] = row_in ? cols_in : 0u;                                     \
        /* Flags over the linear pixel index: the row's 64-bit window. */     \
        /* Loads are unconditional, at clamped indices, and selected after: \
           under an if lavapipe pays mask bookkeeping. */                     \
        int first = y * w + x0;                                                \
        int wi = first >> 5; /* floor division: arithmetic shift */           \
        uint off = uint(first & 31);                                           \
        uint wa = uint(clamp(wi, 0, words - 1));                               \
        uint wb = uint(clamp(wi + 1, 0, words - 1));                           \
        bool ok0 = row_in && wi >= 0, ok1 = row_in && wi + 1 < words;          \
        uint e0 = load_bits(wa), m0 = load_mask(wa);                           \
        uint e1 = load_bits(wb), m1 = load_mask(wb);                           \
        e0 = ok0 ? e0 : 0u;                                                    \
        m0 = ok0 ? m0 : 0u;                                                    \
        e1 = ok1 ? e1 : 0u;                                                    \
        m1 = ok1 ? m1 : 0u;                                                    \
        /* (e1 << 32 - off) would be undefined for off = 0. */                \
        edge[B] = off == 0u ? e0 : (e0 >> off) | (e1 << (32u - off));          \
        known[B] = off == 0u ? m0 : (m0 >> off) | (m1 << (32u - off));         \
        if (WIDE) {                                                            \
            [[unroll]] for (int q = 0; q < BW / 4; ++q) {                      \
                bool in4 = ((inside[B] >> uint(4 * q)) & 1u) != 0u;            \
                int i4 = clamp((first >> 2) + q, 0, int(quads()) - 1);         \
                vec4 a4 = imageLoad(src4_t, i4);                               \
                vec4 s4 = imageLoad(stat4_t, i4);                              \
                a4 = in4 ? a4 : vec4(0.0);                                     \
                s4 = in4 ? s4 : vec4(0.0);                                     \
                [[unroll]] for (int c = 0; c < 4; ++c) {                       \
                    L[0][B][4 * q + c] = a4[c];                                \
                    st[B][4 * q + c] = s4[c];                                  \
                }                                                              \
            }                                                                  \
        } else {                                                               \
            [[unroll]] for (int c = 0; c < BW; ++c) {                          \
                bool in1 = ((inside[B] >> uint(c)) & 1u) != 0u;                \
                uint p = uint(clamp(first + c, 0, int(pc.npix) - 1));          \
                float a1 = load_src(p);                                        \
                float s1 = load_stat(p);                                       \
                L[0][B][c] = in1 ? a1 : 0.0;                                   \
                st[B][c] = in1 ? s1 : 0.0;                                     \
            }                                                                  \
        }                                                                      \
        /* Coefficients of row r - 1 (its flags above and below now known),  \
           on the columns level 1 steps. A neighbor is coupled if inside,     \
           not separated by an edge (both edge pixels) and not known: one     \
           bit mask per direction for the whole row, their per-column count   \
           as three bit planes, and D = w_stat + w_spat·count looked up. */   \
        {                                                                      \
            const int U = (B + 2) % 4, M = (B + 3) % 4, D = B; /* r-2, r-1, r */ \
            const int CB = (B + 3) % 4;                                        \
            uint eM = edge[M];                                                 \
            uint kl = (inside[M] << 1) & ~(eM & (eM << 1)) & ~(known[M] << 1); \
            uint kr = (inside[M] >> 1) & ~(eM & (eM >> 1)) & ~(known[M] >> 1); \
            uint ku = inside[U] & ~(eM & edge[U]) & ~known[U];                 \
            uint kd = inside[D] & ~(eM & edge[D]) & ~known[D];                 \
            uint s1 = kl ^ kr, c1 = kl & kr, s2 = ku ^ kd, c2 = ku & kd;       \
            uint n0 = s1 ^ s2, carry = s1 & s2;                                \
            uint n1 = c1 ^ c2 ^ carry;                                         \
            uint n2 = (c1 & c2) | ((c1 ^ c2) & carry);                         \
            [[unroll]] for (int c = 1; c < BW - 1; ++c) {                      \
                uint bit = 1u << uint(c);                                      \
                bool x0 = (n0 & bit) != 0u, x1 = (n1 & bit) != 0u;             \
                bool x2 = (n2 & bit) != 0u;                                    \
                float bn = x2 ? bn_of[4]                                       \
                    : (x1 ? (x0 ? bn_of[3] : bn_of[2]) : (x0 ? bn_of[1] : bn_of[0])); \
                float ws = x2 ? ws_of[4]                                       \
                    : (x1 ? (x0 ? ws_of[3] : ws_of[2]) : (x0 ? ws_of[1] : ws_of[0])); \
                ca[CB][c] = st[M][c] * ws;                                     \
                cl[CB][c] = (kl & bit) != 0u ? bn : 0.0;                       \
                cr[CB][c] = (kr & bit) != 0u ? bn : 0.0;                       \
                cu[CB][c] = (ku & bit) != 0u ? bn : 0.0;                       \
                cd[CB][c] = (kd & bit) != 0u ? bn : 0.0;                       \
            }                                                                  \
        }                                                                      \
        /* Level t + 1 of row r - 1 - t from level t's rows r - 2 - t ..      \
           r - t; the last level is row r - STEPS, final. */                  \
        LEVEL(0, (B + 2) % 4, (B + 3) % 4, B, (B + 3) % 4)                     \
        LEVEL(1, (B + 1) % 4, (B + 2) % 4, (B + 3) % 4, (B + 2) % 4)           \
        LEVEL(2, B, (B + 1) % 4, (B + 2) % 4, (B + 1) % 4)                     \
        {                                                                      \
            /* Level 4: row r - 4 from level 3's rows r - 5, r - 4, r - 3. */ \
            const int U = (B + 3) % 4, M = B, D = (B + 1) % 4;                 \
            const int CB = B;                                                  \
            float o[BW];                                                       \
            [[unroll]] for (int c = STEPS; c < BW - STEPS; ++c) {              \
                float star = ca[CB][c] + cl[CB][c] * L[3][M][c - 1]            \
                    + cr[CB][c] * L[3][M][c + 1] + cu[CB][c] * L[3][U][c]      \
                    + cd[CB][c] * L[3][D][c];                                  \
                float s = L[3][M][c];                                          \
                o[c] = min(s + temp[3] * (star - s), 1.0);                     \
            }                                                                  \
            /* Row r - 4 is a tile row for r in [2 STEPS, rows). */           \
            int yo = y - STEPS;                                                \
            if (r >= 2 * STEPS && yo >= 0 && yo < h) {                         \
                uint ins = cols_in;                                            \
                if (WIDE) {                                                    \
                    [[unroll]] for (int q = STEPS / 4; q < (STEPS + TILE_W) / 4; ++q) { \
                        if (((ins >> uint(4 * q)) & 1u) != 0u) {               \
                            dst4[uint((yo * w + x0) >> 2) + uint(q)] =         \
                                vec4(o[4 * q], o[4 * q + 1], o[4 * q + 2], o[4 * q + 3]); \
                        }                                                      \
                    }                                                          \
                } else {                                                       \
                    [[unroll]] for (int c = STEPS; c < STEPS + TILE_W; ++c) {  \
                        if (((ins >> uint(c)) & 1u) != 0u) {                   \
                            uint p = uint(yo * w + x0 + c);                    \
                            dst4[p >> 2][p & 3u] = o[c];                       \
                        }                                                      \
                    }                                                          \
                }                                                              \
            }                                                                  \
        }                                                                      \
    }

// Level T + 1 of one row from level T's rows in slots SU (above), SM (the
// row) and SD (below) with the row's coefficients in slot CB; the result
// goes to level T + 1's slot SM (the row's own slot).
// The reference clamps to [0, 1]; only the upper bound can bind (s* may
// round above 1). The lower one never does, for 0 < T <= 1 (Params::validate
// keeps T0 in (0, 1], and T0·((k_max − t)·(1/k_max)) rounds to at most T0):
// s* >= 0 as a sum of products of non-negative values, so star − s >= −s
// exactly after rounding, T·(star − s) >= star − s, and s plus it >= 0,
// fused or not. Leaving out the max is bit-identical and 3 % faster.
#define LEVEL(T, SU, SM, SD, CB)                                               \
    {                                                                          \
        [[unroll]] for (int c = T + 1; c < BW - 1 - T; ++c) {                  \
            /* Order left, right, up, down, as in the reference. */           \
            float star = ca[CB][c] + cl[CB][c] * L[T][SM][c - 1]               \
                + cr[CB][c] * L[T][SM][c + 1] + cu[CB][c] * L[T][SU][c]        \
                + cd[CB][c] * L[T][SD][c];                                     \
            float s = L[T][SM][c];                                             \
            L[T + 1][SM][c] = min(s + temp[T] * (star - s), 1.0);              \
        }                                                                      \
    }

    for (int R0 = 0; R0 < rows; R0 += 4) {
        ROW(0, 0)
        ROW(1, 1)
        ROW(2, 2)
        ROW(3, 3)
    }
}
