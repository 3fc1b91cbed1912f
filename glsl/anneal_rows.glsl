// The rows path of anneal.comp (GPUs): `pc.steps` damped-Jacobi annealing
// steps in one dispatch (temporal blocking), src -> dst. Twin:
// src/reference/anneal.rs. With USE_SUBGROUP left and right neighbors come
// from subgroup shuffles where the neighbor lane is in the subgroup, else
// (and in the portable build) through shared memory.
//
// A workgroup is one row of WG invocations; invocation `lane` owns image
// column x0 - HALO + lane and the R = ROWS + 2 HALO rows y0 - HALO .. of
// it, kept in registers for all steps. Up and down neighbors are then
// registers; left and right ones come from the neighbor lanes through
// shared memory (or a subgroup shuffle). The block's outermost rows are
// never updated and its outermost lanes read zero padding for their
// missing neighbor, so wrong values enter only at the border and move in
// one pixel per step: after n steps the cells at least n from the border
// are exact; with n <= HALO that includes the core (ROWS rows by
// WG - 2 HALO columns), the only cells written out.
const uint R = ROWS + 2u * HALO;
const uint WG = gl_WorkGroupSize.x;

// Two copies so that one barrier per step suffices; column WG + 1 and 0 are
// padding for the block's outer lanes, never written after the clear.
shared float xchg[2][R][WG + 2u];

const uint C_LEFT = 1u;
const uint C_RIGHT = 2u;
const uint C_UP = 4u;
const uint C_DOWN = 8u;

// Which of pixel p's neighbors are coupled to it: inside the image, not
// separated by an edge (both edge pixels) and not known (masked).
uint coupling(uint x, uint y, uint p) {
    bool ep = is_edge(p);
    uint c = 0u;
    if (x > 0u && !(ep && is_edge(p - 1u)) && !is_known(p - 1u)) {
        c |= C_LEFT;
    }
    if (x + 1u < pc.width && !(ep && is_edge(p + 1u)) && !is_known(p + 1u)) {
        c |= C_RIGHT;
    }
    if (y > 0u && !(ep && is_edge(p - pc.width)) && !is_known(p - pc.width)) {
        c |= C_UP;
    }
    if (y + 1u < pc.height && !(ep && is_edge(p + pc.width)) && !is_known(p + pc.width)) {
        c |= C_DOWN;
    }
    return c;
}

void anneal_rows() {
    uint lane = gl_LocalInvocationID.x;
    int x = int(gl_WorkGroupID.x * (WG - 2u * HALO) + lane) - int(HALO);
    int y0 = int(gl_WorkGroupID.y * ROWS) - int(HALO);
    bool col_in = x >= 0 && x < int(pc.width);

    // State, coupled neighbors and the coefficients of the local minimizer
    // s* = ca + Σ coupled cb·s(m) (src/reference/anneal.rs).
    float s[R];
    uint cp[R];
    float ca[R];
    float cb[R];
    for (uint r = 0u; r < R; ++r) {
        int y = y0 + int(r);
        s[r] = 0.0;
        cp[r] = 0u;
        ca[r] = 0.0;
        cb[r] = 0.0;
        if (col_in && y >= 0 && y < int(pc.height)) {
            uint p = uint(y) * pc.width + uint(x);
            s[r] = load_src(p);
            cp[r] = coupling(uint(x), uint(y), p);
            float den = pc.w_stat + pc.w_spat * float(bitCount(cp[r]));
            ca[r] = pc.w_stat * load_stat(p) / den;
            cb[r] = pc.w_spat / den;
        }
    }

#if USE_SUBGROUP
    // A lane takes a shuffled value only if the shuffled lane index shows it
    // is really its neighbor; otherwise it goes through shared memory.
    uint up_lane = subgroupShuffleUp(lane, 1u);
    uint down_lane = subgroupShuffleDown(lane, 1u);
    uint sgi = gl_SubgroupInvocationID;
    bool sh_left = sgi > 0u && up_lane + 1u == lane;
    bool sh_right = sgi + 1u < gl_SubgroupSize && down_lane == lane + 1u;
    bool publish = !(sh_left && sh_right);
#else
    const bool sh_left = false;
    const bool sh_right = false;
    const bool publish = true;
#endif

    if (lane < 2u) {
        for (uint r = 0u; r < R; ++r) {
            xchg[0][r][lane * (WG + 1u)] = 0.0;
            xchg[1][r][lane * (WG + 1u)] = 0.0;
        }
    }

    for (uint i = 0u; i < pc.steps; ++i) {
        uint t = pc.step0 + i;
        uint b = i & 1u;
        // T_t = T0 (k_max - t) / k_max, as Params::temperature computes it.
        float temp = pc.temperature * (float(pc.k_max - t) * pc.inv_k_max);
        if (publish) {
            for (uint r = 0u; r < R; ++r) {
                xchg[b][r][lane + 1u] = s[r];
            }
        }
        // The copy `b` was last read two steps ago, before the previous
        // step's barrier, so this one barrier orders both hazards.
        memoryBarrierShared();
        barrier();
        float up = s[0];
        for (uint r = 1u; r + 1u < R; ++r) {
            float c = s[r];
#if USE_SUBGROUP
            float l = subgroupShuffleUp(c, 1u);
            float rt = subgroupShuffleDown(c, 1u);
#else
            float l = 0.0;
            float rt = 0.0;
#endif
            if (!sh_left) {
                l = xchg[b][r][lane];
            }
            if (!sh_right) {
                rt = xchg[b][r][lane + 2u];
            }
            uint k = cp[r];
            // Order left, right, up, down, as in the reference.
            float star = ca[r];
            if ((k & C_LEFT) != 0u) {
                star += cb[r] * l;
            }
            if ((k & C_RIGHT) != 0u) {
                star += cb[r] * rt;
            }
            if ((k & C_UP) != 0u) {
                star += cb[r] * up;
            }
            if ((k & C_DOWN) != 0u) {
                star += cb[r] * s[r + 1u];
            }
            up = c;
            s[r] = clamp(c + temp * (star - c), 0.0, 1.0);
        }
    }

    if (col_in && lane >= HALO && lane < WG - HALO) {
        for (uint r = HALO; r < HALO + ROWS; ++r) {
            int y = y0 + int(r);
            if (y < int(pc.height)) {
                uint p = uint(y) * pc.width + uint(x);
                dst4[p >> 2][p & 3u] = s[r];
            }
        }
    }
}
