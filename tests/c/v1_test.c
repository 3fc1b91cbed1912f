/*
 * A program built against the first published header (tests/c/v1/riskseg.h,
 * a frozen copy) and run with today's library: every versioned struct as
 * first published is accepted, filled and written no further than its
 * size, and gives the results the current layouts give.
 *
 *   v1_test
 *
 * Built with -I tests/c/v1 only. Prints "produced N" for every status
 * code seen. Exit status 0 on success.
 */

#include <stdint.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "riskseg.h" /* tests/c/v1/riskseg.h */

#define NCODES 32
static unsigned produced[NCODES];
static int failures;

static void expect_(riskseg_status got, riskseg_status want, const char *what, int line) {
    if ((int)got >= 0 && (int)got < NCODES) produced[got]++;
    if (got != want) {
        fprintf(stderr, "v1_test.c:%d: %s\n  got %d (%s), want %d (%s): %s\n", line, what,
                (int)got, riskseg_status_str(got), (int)want, riskseg_status_str(want),
                riskseg_last_error());
        failures++;
    }
}
#define EXPECT(call, want) expect_((call), (want), #call, __LINE__)
#define OK(call) EXPECT(call, RISKSEG_STATUS_OK)

static void check_(int cond, const char *what, int line) {
    if (!cond) {
        fprintf(stderr, "v1_test.c:%d: check failed: %s\n", line, what);
        failures++;
    }
}
#define CHECK(cond) check_((cond), #cond, __LINE__)

/* A struct followed by bytes the library must not write. */
#define BOXED(type)                                                                   \
    struct {                                                                          \
        type s;                                                                       \
        unsigned char canary[64];                                                     \
    }
static int untouched(const unsigned char *canary) {
    for (int i = 0; i < 64; i++)
        if (canary[i] != 0xA5) return 0;
    return 1;
}

enum { W = 15, H = 8, FRAMES = 4 };

static void make_frame(unsigned f, unsigned char *rgb) {
    for (unsigned y = 0; y < H; y++)
        for (unsigned x = 0; x < W; x++) {
            unsigned char *p = rgb + (y * W + x) * 3;
            unsigned t = (x * 31u + y * 17u) % 13u;
            p[0] = (unsigned char)(60 + 5 * x + t);
            p[1] = (unsigned char)(90 + 7 * y + t);
            p[2] = (unsigned char)(130 + t + f % 2);
            if (f >= 2 && x >= 4 && x < 9 && y >= 2 && y < 6) {
                p[0] = 240;
                p[1] = 20;
                p[2] = 190;
            }
        }
}

int main(void) {
    BOXED(riskseg_params) params;
    BOXED(riskseg_engine_config) config;
    BOXED(riskseg_frame) frame;
    BOXED(riskseg_frame_info) info;
    riskseg_engine *engine = NULL;
    riskseg_stream *old_way = NULL, *reference = NULL, *batched = NULL;
    static unsigned char rgb[W * H * 3], mask[W * H];
    static float out[W * H], ref[W * H];

    /* The _default functions fill exactly the struct as first published. */
    memset(&params, 0xA5, sizeof params);
    OK(riskseg_params_default(&params.s));
    CHECK(untouched(params.canary));
    CHECK(params.s.struct_size == sizeof params.s && params.s.version == RISKSEG_PARAMS_VERSION);
    params.s.bootstrap_frames = 2;
    memset(&config, 0xA5, sizeof config);
    OK(riskseg_engine_config_default(&config.s));
    CHECK(untouched(config.canary));
    CHECK(config.s.struct_size == sizeof config.s && config.s.device_index == -1);
    memset(&frame, 0xA5, sizeof frame);
    OK(riskseg_frame_default(&frame.s));
    CHECK(untouched(frame.canary));
    CHECK(frame.s.struct_size == sizeof frame.s && frame.s.known_mask == NULL);

    OK(riskseg_engine_create(&config.s, &engine));
    if (engine == NULL) return 1;

    /* The external device as first published: accepted, so the first
     * missing handle is what is refused. */
    riskseg_external_device x;
    memset(&x, 0, sizeof x);
    x.struct_size = sizeof x;
    x.version = RISKSEG_EXTERNAL_DEVICE_VERSION;
    riskseg_engine *ext = NULL;
    EXPECT(riskseg_engine_create_external(&x, &ext), RISKSEG_STATUS_NULL_POINTER);
    CHECK(strstr(riskseg_last_error(), "get_instance_proc_addr") != NULL);

    OK(riskseg_stream_create(engine, W, H, &params.s, &old_way));
    OK(riskseg_stream_create(engine, W, H, &params.s, &reference));
    OK(riskseg_stream_create(engine, W, H, &params.s, &batched));
    for (unsigned i = 0; i < W * H; i++) mask[i] = i % 7 == 3;
    frame.s.data = rgb;
    frame.s.stride_bytes = W * 3;
    frame.s.format = RISKSEG_PIXEL_FORMAT_RGB8;
    frame.s.known_mask = mask;
    for (unsigned f = 0; f < FRAMES; f++) {
        make_frame(f, rgb);
        frame.s.timestamp_ns = 1000u + f;
        /* submit2 / wait2 with the first layouts */
        OK(riskseg_stream_submit2(old_way, &frame.s));
        memset(&info, 0xA5, sizeof info);
        info.s.struct_size = sizeof info.s;
        info.s.version = RISKSEG_FRAME_INFO_VERSION;
        OK(riskseg_stream_wait2(old_way, out, W * 4, RISKSEG_OUTPUT_TYPE_F32, &info.s));
        CHECK(untouched(info.canary));
        CHECK(info.s.struct_size == sizeof info.s);
        CHECK(info.s.sequence == f && info.s.timestamp_ns == 1000u + f);
        /* the same frame through the current library's own defaults */
        OK(riskseg_stream_submit2(reference, &frame.s));
        OK(riskseg_stream_wait(reference, ref, W * 4, RISKSEG_OUTPUT_TYPE_F32, NULL));
        CHECK(memcmp(out, ref, sizeof out) == 0);
        /* an array of first-layout infos: the entries are their size apart */
        riskseg_frame_info infos[1];
        memset(infos, 0, sizeof infos);
        infos[0].struct_size = sizeof infos[0];
        infos[0].version = RISKSEG_FRAME_INFO_VERSION;
        const riskseg_frame *frames[1] = {&frame.s};
        riskseg_stream *streams[1] = {batched};
        float *outs[1] = {out};
        OK(riskseg_engine_process_batch(engine, 1, streams, frames, outs, infos));
        CHECK(infos[0].sequence == f && infos[0].timestamp_ns == 1000u + f);
        CHECK(memcmp(out, ref, sizeof out) == 0);
        CHECK(out[3] == RISKSEG_KNOWN);
    }

    /* A size that was never published is still refused. */
    riskseg_params odd = params.s;
    odd.struct_size = sizeof odd + 4;
    riskseg_stream *s = NULL;
    EXPECT(riskseg_stream_create(engine, W, H, &odd, &s), RISKSEG_STATUS_STRUCT_VERSION);
    CHECK(s == NULL);

    OK(riskseg_stream_destroy(batched));
    OK(riskseg_stream_destroy(reference));
    OK(riskseg_stream_destroy(old_way));
    OK(riskseg_engine_destroy(engine));
    for (int i = 0; i < NCODES; i++)
        if (produced[i]) printf("produced %d\n", i);
    if (failures) fprintf(stderr, "v1_test: %d failures\n", failures);
    else printf("v1_test: ok\n");
    return failures ? 1 : 0;
}
