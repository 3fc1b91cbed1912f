// Shared declarations of every riskseg compute shader. The CPU twin of each
// shader is in src/reference/; buffer layouts are documented there and in
// docs/algorithm.md.
layout(local_size_x_id = 0) in;

// Push constants: one block for every kernel (src/kernels.rs `Push`).
layout(push_constant, std430) uniform Push {
    uint width;
    uint height;
    uint npix;
    uint k;
    float inv_two_sigma2;
    uint active_dist2;    // net active iff best d² <= this
    float novelty;        // c in p(b) = Σ w act / (Σ act + c)
    uint edge_threshold;  // edge pixel iff S >= this
    float w_stat;
    float w_spat;
    float temperature;    // T0 of the annealing schedule
    float beta;
    float theta_replace;
    float w_new;          // weight of a prototype created this frame
    uint flags;           // FLAG_*
    float inv_k;          // 1/k, so that host and shader divide identically
    uint k_max;           // annealing steps in all
    float inv_k_max;      // 1/k_max, computed on the host as for inv_k
    uint step0;           // first annealing step of this dispatch
    uint steps;           // annealing steps of this dispatch
    float calibration_a;  // output map sigmoid(a logit(p) + b), FLAG_CALIBRATE
    float calibration_b;
    uint tile_rows;       // tile height of anneal.comp's tiles path
    // The model's split over buffers (src/layout.rs `ModelChunks`, below).
    uint model_per;       // slots per group (all but the last)
    uint model_mul;       // group of slot i: (i * model_mul) >> 8
    uint model_last;      // the last group
    uint model_base;      // the last group's first block in its buffer
    uint model_buffers;   // 1: both groups in buffer 0, else one per group
} pc;

const uint FLAG_CONDITIONAL = 1u;
const uint FLAG_PAPER_EQ3 = 2u;
const uint FLAG_POSTERIOR = 4u;  // new prototypes take max(w_new, p(b))
const uint FLAG_CALIBRATE = 8u; // calibrate the output p(obstacle)
// classify: first apply the previous frame's deferred weight update (its
// p(b) in src, its aux, the learning fields of this push), storing the
// weights (src/stream/mod.rs `Stream::deferred`).
const uint FLAG_PENDING = 16u;
// classify: that update alone, no classification stored (a flush).
const uint FLAG_UPDATE_ONLY = 32u;
// The frame has no mask (the buffer is cleared): learn and replace do not
// load it (`load_mask_if_any`).
const uint FLAG_NO_MASK = 64u;

const uint OCCUPIED = 0xFF000000u;
const uint AUX_HAS = 0x80u;
const uint AUX_ACTIVE = 0x40u;
// Set by learning (learn, replace): the deferred weight update skips the
// pixel (known, past the frame, or already learned by replace).
const uint AUX_SKIP = 0x20u;
const uint AUX_INDEX = 0x1Fu;

layout(std430, set = 0, binding = 0) readonly buffer Frame { uint frame[]; };
// The model's buffers (src/layout.rs `ModelChunks`): element g of binding
// 1, 2, 20 and 21 is group g's buffer; with one buffer every element is
// buffer 0. Every index is a constant (`chunk_slots`).
const uint MODEL_CHUNKS = 8u; // src/layout.rs MODEL_CHUNKS
layout(std430, set = 0, binding = 1) buffer Protos { uint protos[]; } protos_c[MODEL_CHUNKS];
layout(std430, set = 0, binding = 3) buffer Bits { uint bits[]; };
layout(std430, set = 0, binding = 5) buffer Src { float src[]; };
// Every kernel but annealing's rows path takes four consecutive pixels (a
// quad) per invocation and stores their four values with one vec4 store.
// The per-pixel buffers are padded to whole quads (src/stream/resources.rs),
// so the last, partial quad of a frame whose pixel count is not a multiple
// of 4 is in bounds; its pixels past the frame are masked (`quad_outside`).
layout(std430, set = 0, binding = 2) buffer Weights { vec4 weights4[]; } weights_c[MODEL_CHUNKS];
layout(std430, set = 0, binding = 4) buffer Stat { vec4 stat4[]; };
layout(std430, set = 0, binding = 6) buffer Dst { vec4 dst4[]; };
layout(std430, set = 0, binding = 7) buffer Aux { uint aux4[]; }; // 4 aux bytes
// Known pixels (the robot, from the caller's mask), one bit per pixel.
layout(std430, set = 0, binding = 8) readonly buffer Mask { uint mask[]; };
// Prototype replacement, gathered by learn.comp and done by replace.comp
// on a GPU, by learn.comp's own workgroups on a CPU device (src/kernels.rs
// `Buf::Replace`): the quads with a pixel to replace, and their counts
// (zeroed by a fill at the start of every frame that learns). On a GPU one
// list from entry 0 and count 0; on a CPU device workgroup w lists the
// quads of its share of the frame from its share's first quad on, counted
// in count w.
layout(std430, set = 0, binding = 9) buffer Replace { uint replace_list[]; };
layout(std430, set = 0, binding = 10) buffer ReplaceCount { uint replace_counts[]; };
// Slots in use, one byte per pixel (pixel 4q + c in byte c of word q):
// 1 + the highest occupied slot, 0 for none; every slot from it on is
// empty, so the quad kernels stop their prototype loops there
// (src/kernels.rs `Buf::Slots`; kept by replace.glsl, derived from the
// model by `Stream::set_model`).
layout(std430, set = 0, binding = 11) buffer Slots { uint slots4[]; };

// The same buffers as read-only storage texel buffers (src/kernels.rs
// `TEXEL_BINDINGS`): every load but the replacement list's and count's
// goes through these, every store through the storage buffers above (on
// lavapipe an image load costs a fraction of a storage-buffer load, which
// runs a per-lane loop). A kernel never loads a value it stored in the
// same dispatch.
layout(set = 0, binding = 12, r32ui) readonly uniform uimageBuffer frame_t;
// 13 and 14: one-texel views of the model's first buffer, which no kernel
// loads (the quad kernels load the four-texel arrays below).
layout(set = 0, binding = 15, r32ui) readonly uniform uimageBuffer bits_t;
layout(set = 0, binding = 16, r32f) readonly uniform imageBuffer stat_t;
layout(set = 0, binding = 17, r32f) readonly uniform imageBuffer src_t;
layout(set = 0, binding = 18, r32ui) readonly uniform uimageBuffer mask_t;

// Four-texel views of the same buffers, for the quad kernels.
layout(set = 0, binding = 19, rgba32ui) readonly uniform uimageBuffer frame4_t;
layout(set = 0, binding = 20, rgba32ui) readonly uniform uimageBuffer protos4_t[MODEL_CHUNKS];
layout(set = 0, binding = 21, rgba32f) readonly uniform imageBuffer weights4_t[MODEL_CHUNKS];
layout(set = 0, binding = 22, rgba32f) readonly uniform imageBuffer src4_t;
layout(set = 0, binding = 23, rgba32f) readonly uniform imageBuffer stat4_t;
// The aux bytes and the slot counts, four to a texel.
layout(set = 0, binding = 24, r32ui) readonly uniform uimageBuffer aux_t;
layout(set = 0, binding = 25, r32ui) readonly uniform uimageBuffer slots_t;

uint load_frame(uint i) { return imageLoad(frame_t, int(i)).r; }
uint load_bits(uint i) { return imageLoad(bits_t, int(i)).r; }
float load_stat(uint i) { return imageLoad(stat_t, int(i)).r; }
float load_src(uint i) { return imageLoad(src_t, int(i)).r; }
uint load_mask(uint i) { return imageLoad(mask_t, int(i)).r; }
// Mask word i, or 0 where the frame has no mask: a loop whose trip count
// is uniform (0 or 1), which a CPU driver skips where an if would load.
uint load_mask_if_any(uint i) {
    uint m = 0u;
    for (uint n = (pc.flags & FLAG_NO_MASK) != 0u ? 0u : 1u; n > 0u; --n) {
        m = load_mask(i);
    }
    return m;
}
uint load_aux4(uint q) { return imageLoad(aux_t, int(q)).r; } // pixels 4q .. 4q + 3
// The loop bound of quad q's prototype loops: the most slots any of its
// four pixels uses.
uint slots_bound(uint q) {
    uint s = imageLoad(slots_t, int(q)).r;
    return max(max(s & 0xFFu, (s >> 8) & 0xFFu), max((s >> 16) & 0xFFu, s >> 24));
}
// Eq. 9 (src/reference/learn.rs), for replace.glsl and the deferred update
// in classify.comp: β̃ = β·p(b) on conditional frames,
// else β; an occupied slot's weight decays by β̃/k and the winner's gains
// β̃, clamped to [0, 1]. `precise`: no fused multiply-add, bit-identical to
// the reference's separate multiply and add.
float learning_rate(float pb) {
    precise float bt = (pc.flags & FLAG_CONDITIONAL) != 0u ? pc.beta * pb : pc.beta;
    return bt;
}
// The decay factor 1 − β̃/k, the same for every slot of a pixel: the
// prototype loops compute it once, outside the loop.
float weight_decay(float bt) {
    precise float decay = 1.0 - bt * pc.inv_k;
    return decay;
}
float decayed_weight(float w0, float bt, float decay, bool winner) {
    precise float w = clamp(decay * w0 + (winner ? bt : 0.0), 0.0, 1.0);
    return w;
}
float updated_weight(float w0, float bt, bool winner) {
    return decayed_weight(w0, bt, weight_decay(bt), winner);
}
// The classification winner in aux byte a, or none.
uint aux_winner(uint a) {
    return (a & AUX_HAS) != 0u ? (a & AUX_INDEX) : 0xFFFFFFFFu;
}
uint load_aux(uint p) { return (load_aux4(p >> 2) >> (8u * (p & 3u))) & 0xFFu; }

// p(obstacle) written for a known (masked) pixel.
const float KNOWN = -1.0;

// The order of a dispatch's workgroups over the frame. A CPU driver such as
// llvmpipe hands each of its T threads one equal, contiguous run of a
// dispatch's workgroups (x fastest, then y, then z), so where the cost
// varies by region (the slots in use, replacements) one thread would finish
// early and wait. On a CPU device the host dispatches X × Y × T groups
// (src/vk/command.rs `dispatch_size`): thread z's run is the slab
// gl_WorkGroupID.z = z, and its Y rows of X workgroups go to chunks z,
// z + T, z + 2T, … of the frame, so every thread covers the whole frame
// evenly and still walks it in order. A bijection onto [0, X·Y·T); groups
// past the work return. GPUs get T = 1 (the identity). No division: a CPU
// driver divides vectors lane by lane.
uint workgroup_index() {
    return (gl_WorkGroupID.y * gl_NumWorkGroups.z + gl_WorkGroupID.z) * gl_NumWorkGroups.x
        + gl_WorkGroupID.x;
}
// Linear index of this invocation's item (its quad, word or tile),
// whatever the dispatch's shape.
uint pixel_index() {
    return workgroup_index() * gl_WorkGroupSize.x + gl_LocalInvocationID.x;
}

// The model's layout: the slots in two halves, the first h = ceil(k/2)
// slots of every pixel before the other k − h, each half prototype-major
// within blocks of 32 pixels, so that a half's prototypes (or weights) of
// a block are contiguous (h · 128 bytes). A GPU warp (32 lanes) or a CPU
// SIMD group (8 lanes, 32 pixels in the quad kernels) reads one or two
// cache lines per prototype, and a thread's loads form one memory stream
// per half. The prototype loops stop at the slots in use (slots_bound),
// often within the first half, so the unused slots of the second half are
// never fetched (src/layout.rs `model_index`).
//
// Where the model exceeds a buffer (maxStorageBufferRange), the slots form
// more groups of model_per slots (the last may have fewer), each in a
// buffer of its own from block 0, laid out as a half (src/layout.rs
// `ModelChunks`); with one buffer the groups are the two halves and every
// index is the one above. The group of a slot is found without division.
//
// SPLIT_MODEL: the model is split over buffers, and the slot loops also
// walk the buffers past the first. Only the pipelines of streams whose
// model is split set it (src/kernels.rs `split_pipeline_specs`); a
// stream whose model fits one buffer runs pipelines without that code (on
// a CPU driver, code skipped at run time still costs its instructions).
layout(constant_id = 8) const bool SPLIT_MODEL = false;
// Without it the model is in one buffer: two groups, the halves.
uint model_last() { return SPLIT_MODEL ? pc.model_last : 1u; }
uint model_group(uint i) {
    return SPLIT_MODEL ? (i * pc.model_mul) >> 8 : (i < pc.model_per ? 0u : 1u);
}
uint group_slots(uint g) {
    return g < model_last() ? pc.model_per : pc.k - model_last() * pc.model_per;
}
// The buffer of group g.
uint model_buffer(uint g) { return !SPLIT_MODEL || pc.model_buffers == 1u ? 0u : g; }
// Slot i's block b in its buffer, model_buffer(model_group(i)).
uint model_block(uint i, uint b) {
    uint g = model_group(i);
    uint base = g < model_last() ? 0u : pc.model_base;
    return base + b * group_slots(g) + (i - g * pc.model_per);
}
uint model_index(uint i, uint p) {
    return model_block(i, p >> 5) * 32u + (p & 31u);
}

// The texels of quad q's slots (quad q holds pixels 4q .. 4q + 3), for the
// prototype loops: stepped from slot 0's texel and the last group's, not
// model_block in the loop, whose push-constant loads a compiler may not
// hoist past the loop's stores.
struct SlotTexels {
    int lo;       // slot 0's texel (a group before the last: less step·g)
    int hi;       // the last group's first slot's, less 8 × that slot
    int step;     // 8·per
    uint per;     // model_per
    uint last;    // model_last
    uint buffers; // model_buffers
};
SlotTexels slot_texels(uint q) {
    uint b = q >> 3;
    uint last = model_last();
    int lo = int(b * pc.model_per * 8u + (q & 7u));
    int hi = int((pc.model_base + b * group_slots(last)) * 8u + (q & 7u))
        - int(8u * last * pc.model_per);
    return SlotTexels(lo, hi, int(8u * pc.model_per), pc.model_per, last, pc.model_buffers);
}
// Group g's texel of slot i, less 8i.
int group_base(SlotTexels t, uint g) { return g < t.last ? t.lo - t.step * int(g) : t.hi; }
int slot_texel(SlotTexels t, uint i) { return group_base(t, model_group(i)) + 8 * int(i); }

// The prototype loops run once per model buffer d (a constant: the
// descriptor arrays are indexed by constants only, which needs no
// dynamic-indexing feature), over buffer d's slots below the bound:
// slots [first, end), slot i at texel (i < split ? base0 : base1) + 8i.
// With one buffer, buffer 0 has every slot, split at the halves, exactly
// as one loop over one buffer; the other buffers have none.
struct ChunkSlots {
    uint first;
    uint end;
    uint split;
    int base0;
    int base1;
};
ChunkSlots chunk_slots(SlotTexels t, uint d, uint bound) {
    bool one = !SPLIT_MODEL || t.buffers == 1u;
    uint first = one ? 0u : d * t.per;
    uint split = first + t.per;
    uint end = one ? (d == 0u ? bound : 0u) : min(bound, split);
    return ChunkSlots(first, end, split, group_base(t, d), group_base(t, d + 1u));
}
int chunk_texel(ChunkSlots c, uint i) { return (i < c.split ? c.base0 : c.base1) + 8 * int(i); }

// Quads of the frame, the last one partial where the pixel count is not a
// multiple of 4.
uint quads() { return (pc.npix + 3u) >> 2; }
// Bit c set where pixel 4q + c of quad q is past the frame (the tail).
uint quad_outside(uint q) {
    uint left = pc.npix - 4u * q; // >= 1 for q < quads()
    return left >= 4u ? 0u : (0xFu << left) & 0xFu;
}

ivec3 unpack_rgb(uint q) {
    return ivec3(int(q & 0xFFu), int((q >> 8) & 0xFFu), int((q >> 16) & 0xFFu));
}

bool is_edge(uint p) {
    return ((load_bits(p >> 5) >> (p & 31u)) & 1u) == 1u;
}

bool is_known(uint p) {
    return ((load_mask(p >> 5) >> (p & 31u)) & 1u) == 1u;
}
