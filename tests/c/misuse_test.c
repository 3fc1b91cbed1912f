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

int main(int argc, char **argv) {
    if (argc == 2 && !strcmp(argv[1], "--quick")) {
        rounds = 4;
        engine_rounds = 0;
    } else if (argc != 1) {
        fprintf(stderr, "usage: misuse_test [--quick]\n");
        return 2;
    }
    OK(riskseg_engine_create(NULL, &engine));
    if (engine != NULL) {
        check_stale_handles();
        check_buffer_lengths();
        OK(riskseg_engine_destroy(engine));
    }
    for (int i = 0; i < NCODES; i++)
        if (produced[i]) printf("produced %d\n", i);
    if (failures) fprintf(stderr, "misuse_test: %d failures\n", failures);
    else printf("misuse_test: ok\n");
    return failures ? 1 : 0;
}
