/*
 * The C API's contract, checked from C: every status code a call can
 * produce on this machine, the last-error message, handle checks, pixel
 * formats and strides, the non-blocking calls, and use from threads.
 *
 *   status_test [--validation] [--no-oom]     the main checks
 *   status_test --expect loader|vulkan        engine creation must fail
 *                                             with that status (the test
 *                                             harness breaks the loader or
 *                                             the driver list first)
 *
 * Prints "produced N" for every status code seen, for tests/c_api.rs to
 * check that together the runs produce every code. Exit status 0 on
 * success.
 */

#include <math.h>
#include <pthread.h>
#include <stdint.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <sys/resource.h>
#include <unistd.h>

#include "riskseg.h"

#define NCODES 32
static unsigned produced[NCODES];
static int failures;

static void expect_(riskseg_status got, riskseg_status want, const char *what, int line) {
    if ((int)got >= 0 && (int)got < NCODES) produced[got]++;
    const char *msg = riskseg_last_error();
    if (got != want) {
        fprintf(stderr, "status_test.c:%d: %s\n  got %d (%s), want %d (%s): %s\n", line, what,
                (int)got, riskseg_status_str(got), (int)want, riskseg_status_str(want), msg);
        failures++;
    } else if (want != RISKSEG_STATUS_OK && msg[0] == '\0') {
        fprintf(stderr, "status_test.c:%d: %s: no last-error message\n", line, what);
        failures++;
    } else if (want == RISKSEG_STATUS_OK && msg[0] != '\0') {
        fprintf(stderr, "status_test.c:%d: %s: message after success: %s\n", line, what, msg);
        failures++;
    }
}
#define EXPECT(call, want) expect_((call), (want), #call, __LINE__)
#define OK(call) EXPECT(call, RISKSEG_STATUS_OK)

static void check_(int cond, const char *what, int line) {
    if (!cond) {
        fprintf(stderr, "status_test.c:%d: check failed: %s\n", line, what);
        failures++;
    }
}
#define CHECK(cond) check_((cond), #cond, __LINE__)

/* The message contains `needle`: the detail names what is wrong. */
#define MESSAGE_HAS(needle) CHECK(strstr(riskseg_last_error(), (needle)) != NULL)

enum { W = 17, H = 9, FRAMES = 4 }; /* odd on purpose: not a workgroup multiple */

/* Frame `f` as tight RGB: a textured background and, from frame 2, a
 * bright block. */
static void make_frame(unsigned f, unsigned char *rgb) {
    for (unsigned y = 0; y < H; y++)
        for (unsigned x = 0; x < W; x++) {
            unsigned char *p = rgb + (y * W + x) * 3;
            unsigned t = (x * 37u + y * 91u) % 23u;
            p[0] = (unsigned char)(50 + 4 * x + t);
            p[1] = (unsigned char)(80 + 6 * y + t);
            p[2] = (unsigned char)(120 + t + f % 2);
            if (f >= 2 && x >= 4 && x < 9 && y >= 2 && y < 6) {
                p[0] = 250;
                p[1] = 30;
                p[2] = 200;
            }
        }
}

struct layout {
    riskseg_pixel_format format;
    int bytes, r, g, b, a;
    size_t pad;
};

/* Lays out tight RGB in `l` with `pad` bytes after each row. */
static size_t lay_out(const unsigned char *rgb, const struct layout *l, unsigned char *dst) {
    size_t stride = (size_t)W * l->bytes + l->pad;
    memset(dst, 0xEE, stride * H);
    for (unsigned y = 0; y < H; y++)
        for (unsigned x = 0; x < W; x++) {
            const unsigned char *s = rgb + (y * W + x) * 3;
            unsigned char *d = dst + y * stride + (size_t)x * l->bytes;
            d[l->r] = s[0];
            d[l->g] = s[1];
            d[l->b] = s[2];
            if (l->a >= 0) d[l->a] = (unsigned char)(x * 13u); /* must be ignored */
        }
    return stride;
}

static riskseg_engine *engine;
static riskseg_params params;

static riskseg_stream *new_stream(void) {
    riskseg_stream *s = NULL;
    OK(riskseg_stream_create(engine, W, H, &params, &s));
    return s;
}

/* Statuses that need no engine. */
static void check_static(void) {
    CHECK(riskseg_version() != NULL && riskseg_version()[0] != '\0');
    for (int i = 0; i < 19; i++) {
        const char *s = riskseg_status_str((riskseg_status)i);
        CHECK(s != NULL && s[0] != '\0' && strcmp(s, "unknown status") != 0);
        for (int j = 0; j < i; j++) CHECK(strcmp(s, riskseg_status_str((riskseg_status)j)) != 0);
    }
    CHECK(strcmp(riskseg_status_str((riskseg_status)19), "unknown status") == 0);
    CHECK(strcmp(riskseg_status_str((riskseg_status)-1), "unknown status") == 0);

    EXPECT(riskseg_params_default(NULL), RISKSEG_STATUS_NULL_POINTER);
    MESSAGE_HAS("params");
    EXPECT(riskseg_engine_config_default(NULL), RISKSEG_STATUS_NULL_POINTER);
    EXPECT(riskseg_engine_create(NULL, NULL), RISKSEG_STATUS_NULL_POINTER);
    EXPECT(riskseg_engine_destroy(NULL), RISKSEG_STATUS_OK);
    EXPECT(riskseg_stream_destroy(NULL), RISKSEG_STATUS_OK);

    /* _init takes only sizes the struct has been published with */
    EXPECT(riskseg_params_init(&params, sizeof params - 4), RISKSEG_STATUS_STRUCT_VERSION);
    MESSAGE_HAS("struct_size");
    EXPECT(riskseg_engine_config_init(NULL, sizeof(riskseg_engine_config)),
           RISKSEG_STATUS_NULL_POINTER);
    EXPECT(riskseg_frame_init(NULL, sizeof(riskseg_frame)), RISKSEG_STATUS_NULL_POINTER);
    OK(riskseg_params_init(&params, sizeof params));
    OK(riskseg_params_default(&params));
    CHECK(params.struct_size == sizeof params && params.version == RISKSEG_PARAMS_VERSION);
    CHECK(params.k >= 1 && params.k <= 16 && params.beta >= 0.0f && params.beta <= 1.0f);
    CHECK(params.criterion == RISKSEG_CRITERION_PAPER_EQ3);
    CHECK(params.learning == RISKSEG_LEARNING_CONDITIONAL);
    CHECK(params.new_weight == RISKSEG_NEW_WEIGHT_INIT ||
          params.new_weight == RISKSEG_NEW_WEIGHT_POSTERIOR);
    /* background for two frames, then the block is new */
    params.bootstrap_frames = 2;
}

/* Engine creation that must fail before or at device selection. */
static void check_engine_config(void) {
    riskseg_engine_config c;
    riskseg_engine *e = (riskseg_engine *)&c; /* must be reset to NULL */

    OK(riskseg_engine_config_default(&c));
    CHECK(c.struct_size == sizeof c && c.version == RISKSEG_ENGINE_CONFIG_VERSION);
    CHECK(c.device_index == -1 && c.device_name == NULL && c.validation == 0);

    c.struct_size -= 4;
    EXPECT(riskseg_engine_create(&c, &e), RISKSEG_STATUS_STRUCT_VERSION);
    CHECK(e == NULL);
    MESSAGE_HAS("struct_size");
    OK(riskseg_engine_config_default(&c));
    c.version = RISKSEG_ENGINE_CONFIG_VERSION + 1;
    EXPECT(riskseg_engine_create(&c, &e), RISKSEG_STATUS_STRUCT_VERSION);

    OK(riskseg_engine_config_default(&c));
    c.device_index = 0;
    c.device_name = "llvmpipe";
    EXPECT(riskseg_engine_create(&c, &e), RISKSEG_STATUS_INVALID_ARGUMENT);
    c.device_index = -7;
    c.device_name = NULL;
    EXPECT(riskseg_engine_create(&c, &e), RISKSEG_STATUS_INVALID_ARGUMENT);
    c.device_index = -1;
    c.device_name = "\xff\xfe not UTF-8";
    EXPECT(riskseg_engine_create(&c, &e), RISKSEG_STATUS_INVALID_ARGUMENT);
    MESSAGE_HAS("UTF-8");

    c.device_name = "no such device, surely";
    EXPECT(riskseg_engine_create(&c, &e), RISKSEG_STATUS_NO_DEVICE);
    c.device_name = NULL;
    c.device_index = 999;
    EXPECT(riskseg_engine_create(&c, &e), RISKSEG_STATUS_NO_DEVICE);
    CHECK(e == NULL);

    /* The external path checks its struct before touching any handle. */
    riskseg_external_device x;
    memset(&x, 0, sizeof x);
    EXPECT(riskseg_engine_create_external(NULL, &e), RISKSEG_STATUS_NULL_POINTER);
    EXPECT(riskseg_engine_create_external(&x, &e), RISKSEG_STATUS_STRUCT_VERSION);
    x.struct_size = sizeof x;
    x.version = RISKSEG_EXTERNAL_DEVICE_VERSION;
    EXPECT(riskseg_engine_create_external(&x, NULL), RISKSEG_STATUS_NULL_POINTER);
    EXPECT(riskseg_engine_create_external(&x, &e), RISKSEG_STATUS_NULL_POINTER);
    MESSAGE_HAS("get_instance_proc_addr");
    CHECK(e == NULL);
}

static void check_stream_create(void) {
    riskseg_stream *s = (riskseg_stream *)&params;
    riskseg_params p = params;
    int not_a_handle = 0;

    EXPECT(riskseg_stream_create(NULL, W, H, &p, &s), RISKSEG_STATUS_NULL_POINTER);
    CHECK(s == NULL);
    EXPECT(riskseg_stream_create(engine, W, H, &p, NULL), RISKSEG_STATUS_NULL_POINTER);
    EXPECT(riskseg_stream_create((riskseg_engine *)&not_a_handle, W, H, &p, &s),
           RISKSEG_STATUS_INVALID_HANDLE);
    EXPECT(riskseg_stream_create(engine, 0, H, &p, &s), RISKSEG_STATUS_INVALID_FRAME_SIZE);
    EXPECT(riskseg_stream_create(engine, W, 0, &p, &s), RISKSEG_STATUS_INVALID_FRAME_SIZE);
    EXPECT(riskseg_stream_create(engine, 65536, 65536, &p, &s),
           RISKSEG_STATUS_INVALID_FRAME_SIZE);
    CHECK(s == NULL);

    p.k = 0;
    EXPECT(riskseg_stream_create(engine, W, H, &p, &s), RISKSEG_STATUS_INVALID_PARAM);
    MESSAGE_HAS("`k`");
    p = params;
    p.beta = NAN;
    EXPECT(riskseg_stream_create(engine, W, H, &p, &s), RISKSEG_STATUS_INVALID_PARAM);
    MESSAGE_HAS("beta");
    p = params;
    p.sigma = 0.0f;
    EXPECT(riskseg_stream_create(engine, W, H, &p, &s), RISKSEG_STATUS_INVALID_PARAM);
    p = params;
    p.criterion = (riskseg_criterion)7;
    EXPECT(riskseg_stream_create(engine, W, H, &p, &s), RISKSEG_STATUS_UNSUPPORTED_FORMAT);
    p = params;
    p.learning = (riskseg_learning)-1;
    EXPECT(riskseg_stream_create(engine, W, H, &p, &s), RISKSEG_STATUS_UNSUPPORTED_FORMAT);
    p = params;
    p.new_weight = (riskseg_new_weight)2;
    EXPECT(riskseg_stream_create(engine, W, H, &p, &s), RISKSEG_STATUS_UNSUPPORTED_FORMAT);
    MESSAGE_HAS("new_weight");
    p = params;
    p.new_weight = RISKSEG_NEW_WEIGHT_POSTERIOR;
    OK(riskseg_stream_create(engine, W, H, &p, &s));
    OK(riskseg_stream_destroy(s));
    s = NULL;
    p = params;
    p.version = 0;
    EXPECT(riskseg_stream_create(engine, W, H, &p, &s), RISKSEG_STATUS_STRUCT_VERSION);
    MESSAGE_HAS("riskseg_params_default");
    p = params;
    p.struct_size = sizeof p - 4; /* an older, smaller struct */
    EXPECT(riskseg_stream_create(engine, W, H, &p, &s), RISKSEG_STATUS_STRUCT_VERSION);
    p.struct_size = sizeof p + 8; /* a newer, larger one */
    EXPECT(riskseg_stream_create(engine, W, H, &p, &s), RISKSEG_STATUS_STRUCT_VERSION);
    CHECK(s == NULL);

    /* NULL params: the defaults. */
    OK(riskseg_stream_create(engine, W, H, NULL, &s));
    CHECK(s != NULL);
    OK(riskseg_stream_destroy(s));
}

/* Bad arguments to the per-frame calls; none of them may start a frame. */
static void check_frame_arguments(riskseg_stream *s) {
    static unsigned char rgb[W * H * 3];
    static float out[W * H];
    size_t row = W * 3;
    uint64_t index = 99;

    EXPECT(riskseg_stream_process(NULL, rgb, row, RISKSEG_PIXEL_FORMAT_RGB8, out, W * 4,
                                  RISKSEG_OUTPUT_TYPE_F32, NULL),
           RISKSEG_STATUS_NULL_POINTER);
    EXPECT(riskseg_stream_process(s, NULL, row, RISKSEG_PIXEL_FORMAT_RGB8, out, W * 4,
                                  RISKSEG_OUTPUT_TYPE_F32, NULL),
           RISKSEG_STATUS_NULL_POINTER);
    MESSAGE_HAS("pixels");
    EXPECT(riskseg_stream_process(s, rgb, row, RISKSEG_PIXEL_FORMAT_RGB8, NULL, W * 4,
                                  RISKSEG_OUTPUT_TYPE_F32, NULL),
           RISKSEG_STATUS_NULL_POINTER);
    EXPECT(riskseg_stream_process(s, rgb, row - 1, RISKSEG_PIXEL_FORMAT_RGB8, out, W * 4,
                                  RISKSEG_OUTPUT_TYPE_F32, NULL),
           RISKSEG_STATUS_INVALID_STRIDE);
    MESSAGE_HAS("smaller than one row");
    EXPECT(riskseg_stream_process(s, rgb, 0, RISKSEG_PIXEL_FORMAT_RGB8, out, W * 4,
                                  RISKSEG_OUTPUT_TYPE_F32, NULL),
           RISKSEG_STATUS_INVALID_STRIDE);
    /* RGBA needs 4 bytes a pixel: a tight RGB stride is too small. */
    EXPECT(riskseg_stream_process(s, rgb, row, RISKSEG_PIXEL_FORMAT_RGBA8, out, W * 4,
                                  RISKSEG_OUTPUT_TYPE_F32, NULL),
           RISKSEG_STATUS_INVALID_STRIDE);
    EXPECT(riskseg_stream_process(s, rgb, SIZE_MAX / 2, RISKSEG_PIXEL_FORMAT_RGB8, out, W * 4,
                                  RISKSEG_OUTPUT_TYPE_F32, NULL),
           RISKSEG_STATUS_INVALID_STRIDE);
    EXPECT(riskseg_stream_process(s, rgb, row, RISKSEG_PIXEL_FORMAT_RGB8, out, W * 4 - 1,
                                  RISKSEG_OUTPUT_TYPE_F32, NULL),
           RISKSEG_STATUS_INVALID_STRIDE);
    EXPECT(riskseg_stream_process(s, rgb, row, RISKSEG_PIXEL_FORMAT_RGB8, out, W - 1,
                                  RISKSEG_OUTPUT_TYPE_U8, NULL),
           RISKSEG_STATUS_INVALID_STRIDE);
    EXPECT(riskseg_stream_process(s, rgb, row, (riskseg_pixel_format)4, out, W * 4,
                                  RISKSEG_OUTPUT_TYPE_F32, NULL),
           RISKSEG_STATUS_UNSUPPORTED_FORMAT);
    MESSAGE_HAS("pixel format");
    EXPECT(riskseg_stream_process(s, rgb, row, (riskseg_pixel_format)-1, out, W * 4,
                                  RISKSEG_OUTPUT_TYPE_F32, NULL),
           RISKSEG_STATUS_UNSUPPORTED_FORMAT);
    EXPECT(riskseg_stream_process(s, rgb, row, RISKSEG_PIXEL_FORMAT_RGB8, out, W * 4,
                                  (riskseg_output_type)2, NULL),
           RISKSEG_STATUS_UNSUPPORTED_FORMAT);
    MESSAGE_HAS("output type");
    EXPECT(riskseg_stream_submit(s, NULL, row, RISKSEG_PIXEL_FORMAT_RGB8),
           RISKSEG_STATUS_NULL_POINTER);
    EXPECT(riskseg_stream_submit(s, rgb, row - 3, RISKSEG_PIXEL_FORMAT_BGR8),
           RISKSEG_STATUS_INVALID_STRIDE);
    EXPECT(riskseg_stream_submit(s, rgb, row, (riskseg_pixel_format)9),
           RISKSEG_STATUS_UNSUPPORTED_FORMAT);
    EXPECT(riskseg_stream_poll(s, NULL), RISKSEG_STATUS_NULL_POINTER);
    EXPECT(riskseg_stream_frame_index(s, NULL), RISKSEG_STATUS_NULL_POINTER);
    EXPECT(riskseg_stream_set_timings(NULL, false), RISKSEG_STATUS_NULL_POINTER);
    EXPECT(riskseg_stream_wait(s, out, W * 4, RISKSEG_OUTPUT_TYPE_F32, NULL),
           RISKSEG_STATUS_NOTHING_IN_FLIGHT);
    /* Record checks its handles before the stream does anything. */
    EXPECT(riskseg_stream_record(s, NULL, (riskseg_vk_buffer)1, 0, (riskseg_vk_buffer)1, 0),
           RISKSEG_STATUS_NULL_POINTER);
    MESSAGE_HAS("cmd");
    EXPECT(riskseg_stream_record(s, (riskseg_vk_command_buffer)1, (riskseg_vk_buffer)0, 0,
                                 (riskseg_vk_buffer)1, 0),
           RISKSEG_STATUS_NULL_POINTER);
    EXPECT(riskseg_stream_record(s, (riskseg_vk_command_buffer)1, (riskseg_vk_buffer)1, 0,
                                 (riskseg_vk_buffer)0, 0),
           RISKSEG_STATUS_NULL_POINTER);
    OK(riskseg_stream_frame_index(s, &index));
    CHECK(index == 0);
}

/* Every layout, padded strides and u8 / unaligned f32 output give the
 * same p(obstacle) as tight RGB into tight f32. */
static void check_formats(void) {
    static const struct layout layouts[] = {
        {RISKSEG_PIXEL_FORMAT_RGB8, 3, 0, 1, 2, -1, 0},
        {RISKSEG_PIXEL_FORMAT_BGR8, 3, 2, 1, 0, -1, 5},
        {RISKSEG_PIXEL_FORMAT_RGBA8, 4, 0, 1, 2, 3, 0},
        {RISKSEG_PIXEL_FORMAT_BGRA8, 4, 2, 1, 0, 3, 12},
        {RISKSEG_PIXEL_FORMAT_RGB8, 3, 0, 1, 2, -1, 1}, /* for u8 output */
    };
    enum { N = sizeof layouts / sizeof layouts[0] };
    riskseg_stream *s[N];
    static unsigned char rgb[W * H * 3], staged[H * (W * 4 + 16)];
    static float ref[W * H];
    /* f32 rows of W floats plus 3 bytes, starting one byte in: unaligned */
    static unsigned char out_f32[1 + H * (W * 4 + 3)], out_u8[H * (W + 7)];
    size_t f32_stride = W * 4 + 3, u8_stride = W + 7;
    int seen_obstacle = 0;

    for (int i = 0; i < N; i++) s[i] = new_stream();
    /* Without timestamps the output is the same, the timings zero. */
    OK(riskseg_stream_set_timings(s[1], false));
    for (unsigned f = 0; f < FRAMES; f++) {
        make_frame(f, rgb);
        riskseg_timings t;
        memset(&t, 0xff, sizeof t);
        size_t stride = lay_out(rgb, &layouts[0], staged);
        OK(riskseg_stream_process(s[0], staged, stride, layouts[0].format, ref, W * 4,
                                  RISKSEG_OUTPUT_TYPE_F32, &t));
        CHECK(t.available == 0 || t.available == 1);
        if (t.available) CHECK(t.total_ms >= 0 && t.edges_ms >= 0 && t.anneal_ms >= 0);
        else CHECK(t.total_ms == 0 && t.edges_ms == 0);
        for (int i = 1; i < N - 1; i++) {
            stride = lay_out(rgb, &layouts[i], staged);
            memset(out_f32, 0x55, sizeof out_f32);
            riskseg_timings none;
            memset(&none, 0xff, sizeof none);
            OK(riskseg_stream_process(s[i], staged, stride, layouts[i].format, out_f32 + 1,
                                      f32_stride, RISKSEG_OUTPUT_TYPE_F32, &none));
            if (i == 1) CHECK(none.available == 0 && none.total_ms == 0);
            for (unsigned y = 0; y < H; y++) {
                float row[W];
                memcpy(row, out_f32 + 1 + y * f32_stride, sizeof row);
                CHECK(memcmp(row, ref + y * W, sizeof row) == 0);
                /* the padding is not written */
                CHECK(y == H - 1 || out_f32[1 + y * f32_stride + W * 4] == 0x55);
            }
        }
        stride = lay_out(rgb, &layouts[N - 1], staged);
        memset(out_u8, 0x55, sizeof out_u8);
        OK(riskseg_stream_process(s[N - 1], staged, stride, layouts[N - 1].format, out_u8,
                                  u8_stride, RISKSEG_OUTPUT_TYPE_U8, NULL));
        for (unsigned y = 0; y < H; y++)
            for (unsigned x = 0; x < W; x++) {
                float p = ref[y * W + x];
                CHECK(p >= 0.0f && p <= 1.0f);
                CHECK(out_u8[y * u8_stride + x] == (unsigned char)lrintf(p * 255.0f));
                if (f == FRAMES - 1 && x == 6 && y == 4) {
                    seen_obstacle = p > 0.5f;
                    if (!seen_obstacle) fprintf(stderr, "p(obstacle) in the block: %g\n", p);
                }
            }
        CHECK(out_u8[W] == 0x55);
    }
    CHECK(seen_obstacle); /* the block appeared after a background */
    for (int i = 0; i < N; i++) {
        uint64_t index = 0;
        OK(riskseg_stream_frame_index(s[i], &index));
        CHECK(index == FRAMES);
        OK(riskseg_stream_destroy(s[i]));
    }
}

/* submit / poll / wait with two frames in flight, and what frames in flight
 * refuse. */
static void check_in_flight(void) {
    static unsigned char rgb[W * H * 3];
    static float out[W * H], ref[2][W * H];
    riskseg_stream *a = new_stream(), *b = new_stream();
    bool done = false;

    for (unsigned f = 0; f + 1 < FRAMES; f += 2) {
        for (unsigned k = 0; k < 2; k++) {
            make_frame(f + k, rgb);
            OK(riskseg_stream_process(a, rgb, W * 3, RISKSEG_PIXEL_FORMAT_RGB8, ref[k], W * 4,
                                      RISKSEG_OUTPUT_TYPE_F32, NULL));
        }
        for (unsigned k = 0; k < 2; k++) {
            make_frame(f + k, rgb);
            OK(riskseg_stream_submit(b, rgb, W * 3, RISKSEG_PIXEL_FORMAT_RGB8));
            memset(rgb, 0, sizeof rgb); /* submit copied the frame */
        }
        /* two frames in flight: a third waits its turn */
        EXPECT(riskseg_stream_submit(b, rgb, W * 3, RISKSEG_PIXEL_FORMAT_RGB8),
               RISKSEG_STATUS_BUSY);
        EXPECT(riskseg_stream_process(b, rgb, W * 3, RISKSEG_PIXEL_FORMAT_RGB8, out, W * 4,
                                      RISKSEG_OUTPUT_TYPE_F32, NULL),
               RISKSEG_STATUS_BUSY);
        /* refused by the frame in flight before cmd is looked at */
        EXPECT(riskseg_stream_record(b, (riskseg_vk_command_buffer)1, (riskseg_vk_buffer)1, 0,
                                     (riskseg_vk_buffer)1, 0),
               RISKSEG_STATUS_BUSY);
        /* a wait refused for its arguments keeps the frame in flight */
        EXPECT(riskseg_stream_wait(b, out, W * 4, (riskseg_output_type)7, NULL),
               RISKSEG_STATUS_UNSUPPORTED_FORMAT);
        EXPECT(riskseg_stream_wait(b, NULL, W * 4, RISKSEG_OUTPUT_TYPE_F32, NULL),
               RISKSEG_STATUS_NULL_POINTER);
        unsigned polls = 0;
        do {
            OK(riskseg_stream_poll(b, &done));
            if (!done) usleep(1000);
        } while (!done && ++polls < 60000);
        CHECK(done);
        riskseg_timings t;
        /* in submission order */
        OK(riskseg_stream_wait(b, out, W * 4, RISKSEG_OUTPUT_TYPE_F32, &t));
        CHECK(memcmp(out, ref[0], sizeof out) == 0);
        OK(riskseg_stream_wait(b, out, W * 4, RISKSEG_OUTPUT_TYPE_F32, &t));
        CHECK(memcmp(out, ref[1], sizeof out) == 0);
        EXPECT(riskseg_stream_wait(b, out, W * 4, RISKSEG_OUTPUT_TYPE_F32, NULL),
               RISKSEG_STATUS_NOTHING_IN_FLIGHT);
        OK(riskseg_stream_poll(b, &done));
        CHECK(done); /* nothing in flight */
    }
    /* destroy with a frame in flight waits for it */
    OK(riskseg_stream_submit(b, rgb, W * 3, RISKSEG_PIXEL_FORMAT_RGB8));
    OK(riskseg_stream_destroy(b));
    OK(riskseg_stream_destroy(a));
}

/* Destroyed, foreign and mistyped handles. */
static void check_handles(void) {
    static unsigned char rgb[W * H * 3];
    static float out[W * H];
    riskseg_stream *s = new_stream();
    bool done;
    const char *name = NULL;
    size_t count;

    OK(riskseg_engine_device_name(engine, &name));
    CHECK(name != NULL && name[0] != '\0');
    EXPECT(riskseg_engine_device_name(engine, NULL), RISKSEG_STATUS_NULL_POINTER);
    EXPECT(riskseg_engine_device_name(NULL, &name), RISKSEG_STATUS_NULL_POINTER);
    EXPECT(riskseg_engine_take_validation_errors(engine, NULL), RISKSEG_STATUS_NULL_POINTER);
    /* one handle type for the other */
    EXPECT(riskseg_engine_device_name((riskseg_engine *)s, &name),
           RISKSEG_STATUS_INVALID_HANDLE);
    MESSAGE_HAS("riskseg_engine");
    EXPECT(riskseg_stream_poll((riskseg_stream *)engine, &done), RISKSEG_STATUS_INVALID_HANDLE);
    EXPECT(riskseg_engine_destroy((riskseg_engine *)s), RISKSEG_STATUS_INVALID_HANDLE);
    EXPECT(riskseg_stream_destroy((riskseg_stream *)engine), RISKSEG_STATUS_INVALID_HANDLE);
    /* something that never was a handle */
    EXPECT(riskseg_stream_poll((riskseg_stream *)rgb, &done), RISKSEG_STATUS_INVALID_HANDLE);
    EXPECT(riskseg_engine_take_validation_errors((riskseg_engine *)rgb, &count),
           RISKSEG_STATUS_INVALID_HANDLE);

    OK(riskseg_stream_destroy(s));
    /* a destroyed handle (no handle was created since, so no reuse) */
    EXPECT(riskseg_stream_process(s, rgb, W * 3, RISKSEG_PIXEL_FORMAT_RGB8, out, W * 4,
                                  RISKSEG_OUTPUT_TYPE_F32, NULL),
           RISKSEG_STATUS_INVALID_HANDLE);
    MESSAGE_HAS("destroyed");
    EXPECT(riskseg_stream_submit(s, rgb, W * 3, RISKSEG_PIXEL_FORMAT_RGB8),
           RISKSEG_STATUS_INVALID_HANDLE);
    EXPECT(riskseg_stream_wait(s, out, W * 4, RISKSEG_OUTPUT_TYPE_F32, NULL),
           RISKSEG_STATUS_INVALID_HANDLE);
    EXPECT(riskseg_stream_poll(s, &done), RISKSEG_STATUS_INVALID_HANDLE);
    EXPECT(riskseg_stream_record(s, (riskseg_vk_command_buffer)1, (riskseg_vk_buffer)1, 0,
                                 (riskseg_vk_buffer)1, 0),
           RISKSEG_STATUS_INVALID_HANDLE);
    EXPECT(riskseg_stream_destroy(s), RISKSEG_STATUS_INVALID_HANDLE);
}

/* The last error is per thread; streams of one engine on several threads;
 * one stream from two threads (serialized). */
struct worker {
    riskseg_stream *shared;
    const float *ref; /* p of the last frame, from the main thread */
    int failures;
};

static void *worker_main(void *arg) {
    struct worker *w = arg;
    static const unsigned char zero[W * H * 3];
    unsigned char rgb[W * H * 3];
    float out[W * H];
    riskseg_stream *own = NULL;

    if (riskseg_params_default(NULL) != RISKSEG_STATUS_NULL_POINTER) w->failures++;
    if (strstr(riskseg_last_error(), "params") == NULL) w->failures++;
    if (riskseg_stream_create(engine, W, H, &params, &own) != RISKSEG_STATUS_OK) {
        w->failures++;
        return NULL;
    }
    for (unsigned f = 0; f < FRAMES; f++) {
        make_frame(f, rgb);
        if (riskseg_stream_process(own, rgb, W * 3, RISKSEG_PIXEL_FORMAT_RGB8, out, W * 4,
                                   RISKSEG_OUTPUT_TYPE_F32, NULL) != RISKSEG_STATUS_OK)
            w->failures++;
        if (riskseg_stream_process(w->shared, zero, W * 3, RISKSEG_PIXEL_FORMAT_RGB8, out,
                                   W * 4, RISKSEG_OUTPUT_TYPE_F32, NULL) != RISKSEG_STATUS_OK)
            w->failures++;
    }
    if (riskseg_stream_process(own, rgb, W * 3, RISKSEG_PIXEL_FORMAT_RGB8, out, W * 4,
                               RISKSEG_OUTPUT_TYPE_F32, NULL) != RISKSEG_STATUS_OK)
        w->failures++;
    if (memcmp(out, w->ref, sizeof out) != 0) w->failures++;
    if (riskseg_stream_destroy(own) != RISKSEG_STATUS_OK) w->failures++;
    return NULL;
}

static void check_threads(void) {
    enum { THREADS = 4 };
    static unsigned char rgb[W * H * 3];
    static float ref[W * H];
    riskseg_stream *s = new_stream(), *shared = new_stream();
    for (unsigned f = 0; f <= FRAMES; f++) {
        make_frame(f < FRAMES ? f : FRAMES - 1, rgb);
        OK(riskseg_stream_process(s, rgb, W * 3, RISKSEG_PIXEL_FORMAT_RGB8, ref, W * 4,
                                  RISKSEG_OUTPUT_TYPE_F32, NULL));
    }
    OK(riskseg_stream_destroy(s));

    EXPECT(riskseg_stream_create(engine, 0, H, &params, &s), RISKSEG_STATUS_INVALID_FRAME_SIZE);
    char mine[256];
    snprintf(mine, sizeof mine, "%s", riskseg_last_error());

    pthread_t tid[THREADS];
    struct worker w[THREADS];
    for (int i = 0; i < THREADS; i++) {
        w[i] = (struct worker){shared, ref, 0};
        CHECK(pthread_create(&tid[i], NULL, worker_main, &w[i]) == 0);
    }
    for (int i = 0; i < THREADS; i++) {
        CHECK(pthread_join(tid[i], NULL) == 0);
        CHECK(w[i].failures == 0);
    }
    /* the workers' errors did not touch this thread's message */
    CHECK(strcmp(riskseg_last_error(), mine) == 0);
    uint64_t index = 0;
    OK(riskseg_stream_frame_index(shared, &index));
    CHECK(index == THREADS * FRAMES);
    OK(riskseg_stream_destroy(shared));
}

/* Streams outlive their engine. */
static void check_engine_lifetime(void) {
    static unsigned char rgb[W * H * 3];
    static float out[W * H];
    riskseg_engine *e = NULL;
    riskseg_stream *s = NULL;
    OK(riskseg_engine_create(NULL, &e));
    OK(riskseg_stream_create(e, W, H, &params, &s));
    OK(riskseg_engine_destroy(e));
    EXPECT(riskseg_engine_destroy(e), RISKSEG_STATUS_INVALID_HANDLE);
    make_frame(0, rgb);
    OK(riskseg_stream_process(s, rgb, W * 3, RISKSEG_PIXEL_FORMAT_RGB8, out, W * 4,
                              RISKSEG_OUTPUT_TYPE_F32, NULL));
    OK(riskseg_stream_destroy(s));
}

/* A stream larger than the address space left: OUT_OF_MEMORY, not abort. */
static void check_out_of_memory(void) {
    long pages = 0, resident = 0;
    FILE *f = fopen("/proc/self/statm", "r");
    if (f == NULL) return;
    int n = fscanf(f, "%ld %ld", &pages, &resident);
    fclose(f);
    if (n != 2) return;
    struct rlimit old, lim;
    CHECK(getrlimit(RLIMIT_AS, &old) == 0);
    lim = old;
    lim.rlim_cur = (rlim_t)pages * (rlim_t)sysconf(_SC_PAGESIZE) + ((rlim_t)64 << 20);
    if (old.rlim_cur != RLIM_INFINITY && old.rlim_cur < lim.rlim_cur) return;
    riskseg_params p = params;
    p.k = 8; /* 2048x2048: 128 MiB of weights, twice the room left */
    riskseg_stream *s = NULL;
    CHECK(setrlimit(RLIMIT_AS, &lim) == 0);
    riskseg_status st = riskseg_stream_create(engine, 2048, 2048, &p, &s);
    CHECK(setrlimit(RLIMIT_AS, &old) == 0);
    EXPECT(st, RISKSEG_STATUS_OUT_OF_MEMORY);
    CHECK(s == NULL);
    riskseg_stream_destroy(s);
}

int main(int argc, char **argv) {
    int validation = 0, oom = 1;
    const char *expect = NULL;
    for (int i = 1; i < argc; i++) {
        if (!strcmp(argv[i], "--validation")) validation = 1;
        else if (!strcmp(argv[i], "--no-oom")) oom = 0;
        else if (!strcmp(argv[i], "--expect") && i + 1 < argc) expect = argv[++i];
        else {
            fprintf(stderr, "usage: status_test [--validation] [--no-oom] "
                            "[--expect loader|vulkan]\n");
            return 2;
        }
    }

    if (expect != NULL) {
        riskseg_engine *e = NULL;
        riskseg_status want = !strcmp(expect, "loader") ? RISKSEG_STATUS_LOADER
                                                        : RISKSEG_STATUS_VULKAN;
        EXPECT(riskseg_engine_create(NULL, &e), want);
        CHECK(e == NULL);
    } else {
        check_static();
        check_engine_config();
        riskseg_engine_config c;
        OK(riskseg_engine_config_default(&c));
        c.validation = (uint32_t)validation;
        c.sync_validation = (uint32_t)validation;
        OK(riskseg_engine_create(&c, &engine));
        if (engine != NULL) {
            check_stream_create();
            riskseg_stream *s = new_stream();
            check_frame_arguments(s);
            OK(riskseg_stream_destroy(s));
            check_formats();
            check_in_flight();
            check_handles();
            check_threads();
            check_engine_lifetime();
            size_t errors = 99;
            OK(riskseg_engine_take_validation_errors(engine, &errors));
            if (errors != 0) fprintf(stderr, "validation errors:\n%s\n", riskseg_last_error());
            CHECK(errors == 0);
            if (oom) {
                check_out_of_memory();
                /* the layer reports the failed allocation; that is expected */
                riskseg_engine_take_validation_errors(engine, &errors);
            }
            OK(riskseg_engine_destroy(engine));
        }
    }
    for (int i = 0; i < NCODES; i++)
        if (produced[i]) printf("produced %d\n", i);
    if (failures) fprintf(stderr, "status_test: %d failures\n", failures);
    else printf("status_test: ok\n");
    return failures ? 1 : 0;
}
