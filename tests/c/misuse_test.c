/*
 * The C library under misuse, checked from C: stale handles whose memory
 * has been reused, buffers shorter than the frame, and the header's types
 * (const, RISKSEG_KNOWN) and messages.
 *
 *   misuse_test [--quick]     --quick: fewer rounds (for valgrind)
 *
 * Prints "produced N" for every status code seen (tests/c_api.rs adds them
 * to status_test's). Exit status 0 on success.
 */

#include <stddef.h>
#include <stdint.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "riskseg.h"

#define NCODES 32
static unsigned produced[NCODES];
static int failures;

static void expect_(riskseg_status got, riskseg_status want, const char *what, int line) {
    if ((int)got >= 0 && (int)got < NCODES) produced[got]++;
    const char *msg = riskseg_last_error();
    if (got != want) {
        fprintf(stderr, "misuse_test.c:%d: %s\n  got %d (%s), want %d (%s): %s\n", line, what,
                (int)got, riskseg_status_str(got), (int)want, riskseg_status_str(want), msg);
        failures++;
    } else if (want != RISKSEG_STATUS_OK && msg[0] == '\0') {
        fprintf(stderr, "misuse_test.c:%d: %s: no last-error message\n", line, what);
        failures++;
    }
}
#define EXPECT(call, want) expect_((call), (want), #call, __LINE__)
#define OK(call) EXPECT(call, RISKSEG_STATUS_OK)

static void check_(int cond, const char *what, int line) {
    if (!cond) {
        fprintf(stderr, "misuse_test.c:%d: check failed: %s\n", line, what);
        failures++;
    }
}
#define CHECK(cond) check_((cond), #cond, __LINE__)
#define MESSAGE_HAS(needle) CHECK(strstr(riskseg_last_error(), (needle)) != NULL)

enum { W = 13, H = 7 };

/* The header's types. Calls that change a stream take a non-const
 * riskseg_stream, queries a const one: each initialization is an error
 * (-Werror=incompatible-pointer-types) when the header says otherwise. */
static riskseg_status (*const changes[])(riskseg_stream *, const void *, size_t,
                                         riskseg_pixel_format) = {riskseg_stream_submit};
static riskseg_status (*const polls)(riskseg_stream *, bool *) = riskseg_stream_poll;
static riskseg_status (*const waits)(riskseg_stream *, void *, size_t, riskseg_output_type,
                                     riskseg_timings *) = riskseg_stream_wait;
static riskseg_status (*const submits2)(riskseg_stream *, const riskseg_frame *) =
    riskseg_stream_submit2;
static riskseg_status (*const records)(riskseg_stream *, riskseg_vk_command_buffer,
                                       riskseg_vk_buffer, uint64_t, riskseg_vk_buffer,
                                       uint64_t) = riskseg_stream_record;
static riskseg_status (*const saves)(riskseg_stream *, const char *) = riskseg_stream_save_model;
static riskseg_status (*const loads)(riskseg_stream *, const char *) = riskseg_stream_load_model;
static riskseg_status (*const timings)(riskseg_stream *, bool) = riskseg_stream_set_timings;
static riskseg_status (*const queries)(const riskseg_stream *, uint64_t *) =
    riskseg_stream_frame_index;
static riskseg_status (*const names)(const riskseg_engine *, const char **) =
    riskseg_engine_device_name;
/* RISKSEG_KNOWN is a float, compared with float output without promotion. */
_Static_assert(_Generic(RISKSEG_KNOWN, float: 1, default: 0), "RISKSEG_KNOWN is a float");

static void check_header_types(void) {
    float p = RISKSEG_KNOWN;
    CHECK(p == -1.0f);
    CHECK(changes[0] != NULL && polls != NULL && waits != NULL && submits2 != NULL &&
          records != NULL && saves != NULL && loads != NULL && timings != NULL &&
          queries != NULL && names != NULL);
    /* the status string covers both causes */
    CHECK(strstr(riskseg_status_str(RISKSEG_STATUS_INVALID_STRIDE), "smaller than a row") != NULL);
    CHECK(strstr(riskseg_status_str(RISKSEG_STATUS_INVALID_STRIDE), "overflow") != NULL);
}

static riskseg_engine *engine;
static int rounds = 50, engine_rounds = 2;

/* A destroyed handle stays refused even when the next handle is made at
 * once, which with handles that were heap addresses got the same address
 * (glibc hands a freed block of the same size straight back). */
static void check_stale_handles(void) {
    static unsigned char rgb[W * H * 3];
    static float out[W * H];
    bool done;
    uint64_t index;
    unsigned same_value = 0;

    for (int i = 0; i < rounds; i++) {
        riskseg_stream *old = NULL, *fresh = NULL;
        OK(riskseg_stream_create(engine, W, H, NULL, &old));
        OK(riskseg_stream_destroy(old));
        OK(riskseg_stream_create(engine, W, H, NULL, &fresh));
        same_value += old == fresh;
        EXPECT(riskseg_stream_poll(old, &done), RISKSEG_STATUS_INVALID_HANDLE);
        EXPECT(riskseg_stream_frame_index(old, &index), RISKSEG_STATUS_INVALID_HANDLE);
        EXPECT(riskseg_stream_process(old, rgb, W * 3, RISKSEG_PIXEL_FORMAT_RGB8, out, W * 4,
                                      RISKSEG_OUTPUT_TYPE_F32, NULL),
               RISKSEG_STATUS_INVALID_HANDLE);
        EXPECT(riskseg_stream_destroy(old), RISKSEG_STATUS_INVALID_HANDLE);
        /* the new stream was not touched by the calls on the old one */
        OK(riskseg_stream_frame_index(fresh, &index));
        CHECK(index == 0);
        OK(riskseg_stream_destroy(fresh));
    }
    CHECK(same_value == 0);

    /* Engines: the same. */
    for (int i = 0; i < engine_rounds; i++) {
        riskseg_engine *old = NULL, *fresh = NULL;
        riskseg_stream *s = NULL;
        const char *name = NULL;
        OK(riskseg_engine_create(NULL, &old));
        OK(riskseg_engine_destroy(old));
        OK(riskseg_engine_create(NULL, &fresh));
        CHECK(old != fresh);
        EXPECT(riskseg_engine_device_name(old, &name), RISKSEG_STATUS_INVALID_HANDLE);
        EXPECT(riskseg_stream_create(old, W, H, NULL, &s), RISKSEG_STATUS_INVALID_HANDLE);
        CHECK(s == NULL);
        EXPECT(riskseg_engine_destroy(old), RISKSEG_STATUS_INVALID_HANDLE);
        OK(riskseg_engine_device_name(fresh, &name));
        OK(riskseg_engine_destroy(fresh));
    }

    /* A handle of one type is never a handle of the other, even after the
     * other type's handles come and go. */
    riskseg_stream *s = NULL;
    OK(riskseg_stream_create(engine, W, H, NULL, &s));
    const char *name = NULL;
    EXPECT(riskseg_engine_device_name((riskseg_engine *)s, &name),
           RISKSEG_STATUS_INVALID_HANDLE);
    OK(riskseg_stream_destroy(s));
}

/* Buffers shorter than the frame are refused when their size is given
 * (the _n functions, riskseg_frame.data_bytes and known_mask_bytes), and
 * the results are those of the calls without sizes. */
static void check_buffer_lengths(void) {
    enum { PAD = 5, STRIDE = W * 3 + PAD, OUT_STRIDE = W * 4 + 3 };
    /* the extent: the last row without its padding */
    const size_t in_bytes = (size_t)(H - 1) * STRIDE + W * 3;
    const size_t out_bytes = (size_t)(H - 1) * OUT_STRIDE + W * 4;
    static unsigned char rgb[H * STRIDE], mask[W * H];
    static unsigned char out[H * OUT_STRIDE], ref[H * OUT_STRIDE];
    riskseg_stream *s = NULL, *twin = NULL;
    uint64_t index = 0;
    OK(riskseg_stream_create(engine, W, H, NULL, &s));
    OK(riskseg_stream_create(engine, W, H, NULL, &twin));
    for (size_t i = 0; i < sizeof rgb; i++) rgb[i] = (unsigned char)(i * 7u);
    for (size_t i = 0; i < sizeof mask; i++) mask[i] = i % 4 == 0;

    /* process_n: either buffer one byte short */
    EXPECT(riskseg_stream_process_n(s, rgb, in_bytes - 1, STRIDE, RISKSEG_PIXEL_FORMAT_RGB8, out,
                                    out_bytes, OUT_STRIDE, RISKSEG_OUTPUT_TYPE_F32, NULL),
           RISKSEG_STATUS_INVALID_ARGUMENT);
    MESSAGE_HAS("pixels_bytes");
    EXPECT(riskseg_stream_process_n(s, rgb, in_bytes, STRIDE, RISKSEG_PIXEL_FORMAT_RGB8, out,
                                    out_bytes - 1, OUT_STRIDE, RISKSEG_OUTPUT_TYPE_F32, NULL),
           RISKSEG_STATUS_INVALID_ARGUMENT);
    MESSAGE_HAS("out_bytes");
    EXPECT(riskseg_stream_process_n(s, rgb, 0, STRIDE, RISKSEG_PIXEL_FORMAT_RGB8, out, out_bytes,
                                    OUT_STRIDE, RISKSEG_OUTPUT_TYPE_F32, NULL),
           RISKSEG_STATUS_INVALID_ARGUMENT);
    /* the layout is checked as without sizes */
    EXPECT(riskseg_stream_process_n(s, rgb, in_bytes, W * 3 - 1, RISKSEG_PIXEL_FORMAT_RGB8, out,
                                    out_bytes, OUT_STRIDE, RISKSEG_OUTPUT_TYPE_F32, NULL),
           RISKSEG_STATUS_INVALID_STRIDE);
    MESSAGE_HAS("stride_bytes");
    OK(riskseg_stream_frame_index(s, &index));
    CHECK(index == 0); /* nothing was started */
    /* exactly the extent is enough; results as without sizes */
    OK(riskseg_stream_process_n(s, rgb, in_bytes, STRIDE, RISKSEG_PIXEL_FORMAT_RGB8, out,
                                out_bytes, OUT_STRIDE, RISKSEG_OUTPUT_TYPE_F32, NULL));
    OK(riskseg_stream_process(twin, rgb, STRIDE, RISKSEG_PIXEL_FORMAT_RGB8, ref, OUT_STRIDE,
                              RISKSEG_OUTPUT_TYPE_F32, NULL));
    for (unsigned y = 0; y < H; y++)
        CHECK(memcmp(out + y * OUT_STRIDE, ref + y * OUT_STRIDE, W * 4) == 0);

    /* submit_n / wait_n */
    EXPECT(riskseg_stream_submit_n(s, rgb, in_bytes - 1, STRIDE, RISKSEG_PIXEL_FORMAT_RGB8),
           RISKSEG_STATUS_INVALID_ARGUMENT);
    MESSAGE_HAS("pixels_bytes");
    OK(riskseg_stream_submit_n(s, rgb, sizeof rgb, STRIDE, RISKSEG_PIXEL_FORMAT_RGB8));
    EXPECT(riskseg_stream_wait_n(s, out, out_bytes - 1, OUT_STRIDE, RISKSEG_OUTPUT_TYPE_F32, NULL),
           RISKSEG_STATUS_INVALID_ARGUMENT);
    MESSAGE_HAS("out_bytes");
    /* u8 output: one byte a pixel */
    EXPECT(riskseg_stream_wait_n(s, out, (size_t)(H - 1) * OUT_STRIDE + W - 1, OUT_STRIDE,
                                 RISKSEG_OUTPUT_TYPE_U8, NULL),
           RISKSEG_STATUS_INVALID_ARGUMENT);
    /* the refused waits left the frame in flight */
    OK(riskseg_stream_wait_n(s, out, out_bytes, OUT_STRIDE, RISKSEG_OUTPUT_TYPE_F32, NULL));
    OK(riskseg_stream_process(twin, rgb, STRIDE, RISKSEG_PIXEL_FORMAT_RGB8, ref, OUT_STRIDE,
                              RISKSEG_OUTPUT_TYPE_F32, NULL));
    for (unsigned y = 0; y < H; y++)
        CHECK(memcmp(out + y * OUT_STRIDE, ref + y * OUT_STRIDE, W * 4) == 0);

    /* riskseg_frame of this header: data_bytes and known_mask_bytes */
    riskseg_frame fr;
    OK(riskseg_frame_default(&fr));
    CHECK(fr.struct_size == sizeof fr && fr.data_bytes == 0 && fr.known_mask_bytes == 0);
    fr.stride_bytes = STRIDE;
    fr.format = RISKSEG_PIXEL_FORMAT_RGB8;
    EXPECT(riskseg_stream_submit2(s, &fr), RISKSEG_STATUS_NULL_POINTER);
    MESSAGE_HAS("frame.data");
    fr.data = rgb;
    EXPECT(riskseg_stream_submit2(s, &fr), RISKSEG_STATUS_INVALID_ARGUMENT); /* 0 bytes */
    MESSAGE_HAS("frame.data_bytes");
    fr.data_bytes = in_bytes - 1;
    EXPECT(riskseg_stream_submit2(s, &fr), RISKSEG_STATUS_INVALID_ARGUMENT);
    MESSAGE_HAS("frame.data_bytes");
    fr.stride_bytes = 1;
    EXPECT(riskseg_stream_submit2(s, &fr), RISKSEG_STATUS_INVALID_STRIDE);
    MESSAGE_HAS("frame.stride_bytes");
    fr.stride_bytes = STRIDE;
    fr.data_bytes = in_bytes;
    fr.known_mask = mask;
    fr.known_mask_bytes = W * H - 1;
    EXPECT(riskseg_stream_submit2(s, &fr), RISKSEG_STATUS_INVALID_ARGUMENT);
    MESSAGE_HAS("frame.known_mask_bytes");
    /* in a batch, the entry is named */
    const riskseg_frame *frames[1] = {&fr};
    float *outs[1] = {(float *)(void *)out};
    EXPECT(riskseg_engine_process_batch(engine, 1, &s, frames, outs, NULL),
           RISKSEG_STATUS_INVALID_ARGUMENT);
    MESSAGE_HAS("frames[0].known_mask_bytes");
    fr.known_mask_bytes = W * H;
    OK(riskseg_stream_submit2(s, &fr));
    OK(riskseg_stream_wait(s, out, OUT_STRIDE, RISKSEG_OUTPUT_TYPE_F32, NULL));
    float known;
    memcpy(&known, out, sizeof known);
    CHECK(known == RISKSEG_KNOWN); /* mask[0] is set */

    /* The first layout's size keeps the first layout's meaning: no byte
     * counts, nothing checked (tests/c/v1_test.c does this with that
     * header's own struct). */
    riskseg_frame v1 = fr;
    v1.struct_size = (uint32_t)offsetof(riskseg_frame, data_bytes);
    v1.data_bytes = 0;
    v1.known_mask_bytes = 0;
    OK(riskseg_stream_submit2(s, &v1));
    OK(riskseg_stream_wait(s, out, OUT_STRIDE, RISKSEG_OUTPUT_TYPE_F32, NULL));
    /* sizes between the published ones are refused */
    v1.struct_size += 4;
    EXPECT(riskseg_stream_submit2(s, &v1), RISKSEG_STATUS_STRUCT_VERSION);
    CHECK(riskseg_frame_init(&v1, sizeof v1 - 1) == RISKSEG_STATUS_STRUCT_VERSION);

    OK(riskseg_stream_destroy(twin));
    OK(riskseg_stream_destroy(s));
}

/* The first frame of a stream reports p(obstacle) = 1 at every pixel: the
 * model is empty (docs/c-api.md, "The first frame"). */
static void check_first_frame(void) {
    static unsigned char rgb[W * H * 3];
    static float p[W * H];
    static unsigned char p8[W * H];
    riskseg_stream *s = NULL, *s8 = NULL;
    for (size_t i = 0; i < sizeof rgb; i++) rgb[i] = (unsigned char)(i * 37u % 251u);
    OK(riskseg_stream_create(engine, W, H, NULL, &s));
    OK(riskseg_stream_create(engine, W, H, NULL, &s8));
    OK(riskseg_stream_process_n(s, rgb, sizeof rgb, W * 3, RISKSEG_PIXEL_FORMAT_RGB8, p, sizeof p,
                                W * 4, RISKSEG_OUTPUT_TYPE_F32, NULL));
    OK(riskseg_stream_process_n(s8, rgb, sizeof rgb, W * 3, RISKSEG_PIXEL_FORMAT_RGB8, p8,
                                sizeof p8, W, RISKSEG_OUTPUT_TYPE_U8, NULL));
    unsigned ones = 0, full = 0;
    for (unsigned i = 0; i < W * H; i++) {
        ones += p[i] == 1.0f;
        full += p8[i] == 255;
    }
    CHECK(ones == W * H && full == W * H);
    /* the second frame of the unchanged scene is background */
    OK(riskseg_stream_process_n(s, rgb, sizeof rgb, W * 3, RISKSEG_PIXEL_FORMAT_RGB8, p, sizeof p,
                                W * 4, RISKSEG_OUTPUT_TYPE_F32, NULL));
    float most = 0.0f;
    for (unsigned i = 0; i < W * H; i++) most = p[i] > most ? p[i] : most;
    CHECK(most < 0.01f);
    OK(riskseg_stream_destroy(s8));
    OK(riskseg_stream_destroy(s));
}

int main(int argc, char **argv) {
    if (argc == 2 && !strcmp(argv[1], "--quick")) {
        rounds = 4;
        engine_rounds = 0;
    } else if (argc != 1) {
        fprintf(stderr, "usage: misuse_test [--quick]\n");
        return 2;
    }
    OK(riskseg_engine_create(NULL, &engine));
    check_header_types();
    if (engine != NULL) {
        check_stale_handles();
        check_buffer_lengths();
        check_first_frame();
        OK(riskseg_engine_destroy(engine));
    }
    for (int i = 0; i < NCODES; i++)
        if (produced[i]) printf("produced %d\n", i);
    if (failures) fprintf(stderr, "misuse_test: %d failures\n", failures);
    else printf("misuse_test: ok\n");
    return failures ? 1 : 0;
}
