/*
 * Model files, known-pixel masks with capture timestamps, and batches,
 * checked from C.
 *
 *   model_test DIR      DIR: an existing scratch directory for model files
 *
 * Prints "produced N" for every status code seen (tests/c_api.rs adds them
 * to status_test's). Exit status 0 on success.
 */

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
        fprintf(stderr, "model_test.c:%d: %s\n  got %d (%s), want %d (%s): %s\n", line, what,
                (int)got, riskseg_status_str(got), (int)want, riskseg_status_str(want), msg);
        failures++;
    } else if (want != RISKSEG_STATUS_OK && msg[0] == '\0') {
        fprintf(stderr, "model_test.c:%d: %s: no last-error message\n", line, what);
        failures++;
    }
}
#define EXPECT(call, want) expect_((call), (want), #call, __LINE__)
#define OK(call) EXPECT(call, RISKSEG_STATUS_OK)

static void check_(int cond, const char *what, int line) {
    if (!cond) {
        fprintf(stderr, "model_test.c:%d: check failed: %s\n", line, what);
        failures++;
    }
}
#define CHECK(cond) check_((cond), #cond, __LINE__)

enum { W = 17, H = 9, W2 = 11, H2 = 7, MAXPIX = W * H };

static riskseg_engine *engine;
static char dir[4096];

/* Frame `f` of a `w` x `h` stream as tight RGB: texture, and from frame 2
 * a bright block. */
static void make_frame(unsigned f, unsigned w, unsigned h, unsigned char *rgb) {
    for (unsigned y = 0; y < h; y++)
        for (unsigned x = 0; x < w; x++) {
            unsigned char *p = rgb + (y * w + x) * 3;
            unsigned t = (x * 37u + y * 91u + w) % 23u;
            p[0] = (unsigned char)(50 + 4 * x + t);
            p[1] = (unsigned char)(80 + 6 * y + t);
            p[2] = (unsigned char)(120 + t + f % 2);
            if (f >= 2 && x >= 3 && x < 7 && y >= 2 && y < 5) {
                p[0] = 250;
                p[1] = 30;
                p[2] = 200;
            }
        }
}

static void path_of(char *buf, const char *name) {
    snprintf(buf, 4200, "%s/%s", dir, name);
}

static riskseg_stream *new_stream(unsigned w, unsigned h, const riskseg_params *p) {
    riskseg_stream *s = NULL;
    OK(riskseg_stream_create(engine, w, h, p, &s));
    return s;
}

/* Processes frame `f` on a `w`-wide stream into `out`. */
static void step(riskseg_stream *s, unsigned f, unsigned w, unsigned h, float *out) {
    unsigned char rgb[MAXPIX * 3];
    make_frame(f, w, h, rgb);
    OK(riskseg_stream_process(s, rgb, (size_t)w * 3, RISKSEG_PIXEL_FORMAT_RGB8, out,
                              (size_t)w * sizeof(float), RISKSEG_OUTPUT_TYPE_F32, NULL));
}

static void write_file(const char *path, const unsigned char *data, size_t n) {
    FILE *f = fopen(path, "wb");
    CHECK(f != NULL);
    if (f == NULL) return;
    CHECK(fwrite(data, 1, n, f) == n);
    fclose(f);
}

static unsigned char *read_file(const char *path, size_t *n) {
    FILE *f = fopen(path, "rb");
    CHECK(f != NULL);
    if (f == NULL) return NULL;
    fseek(f, 0, SEEK_END);
    long len = ftell(f);
    fseek(f, 0, SEEK_SET);
    unsigned char *data = malloc((size_t)len);
    CHECK(data != NULL && fread(data, 1, (size_t)len, f) == (size_t)len);
    fclose(f);
    *n = (size_t)len;
    return data;
}

static void check_model_files(void) {
    char path[4200], bad[4200];
    float a[MAXPIX], b[MAXPIX];
    riskseg_stream *sa = new_stream(W, H, NULL);
    for (unsigned f = 0; f < 3; f++) step(sa, f, W, H, a);
    path_of(path, "a.model");
    OK(riskseg_stream_save_model(sa, path));

    /* Load into a fresh stream: both continue identically. */
    riskseg_stream *sb = new_stream(W, H, NULL);
    OK(riskseg_stream_load_model(sb, path));
    uint64_t ia = 0, ib = 1;
    OK(riskseg_stream_frame_index(sa, &ia));
    OK(riskseg_stream_frame_index(sb, &ib));
    CHECK(ia == 3 && ib == 3);
    step(sa, 3, W, H, a);
    step(sb, 3, W, H, b);
    CHECK(memcmp(a, b, sizeof(float) * W * H) == 0);

    /* Bad files: the stream is unchanged and still continues identically. */
    size_t n = 0;
    unsigned char *data = read_file(path, &n);
    if (data != NULL && n > 64) {
        path_of(bad, "corrupt.model");
        data[n / 2] ^= 0x5A;
        write_file(bad, data, n);
        EXPECT(riskseg_stream_load_model(sb, bad), RISKSEG_STATUS_BAD_MODEL_FILE);
        data[n / 2] ^= 0x5A;
        path_of(bad, "truncated.model");
        write_file(bad, data, n / 2);
        EXPECT(riskseg_stream_load_model(sb, bad), RISKSEG_STATUS_BAD_MODEL_FILE);
        path_of(bad, "not.model");
        write_file(bad, (const unsigned char *)"hello, not a model file at all\n", 31);
        EXPECT(riskseg_stream_load_model(sb, bad), RISKSEG_STATUS_BAD_MODEL_FILE);
    }
    free(data);
    path_of(bad, "missing.model");
    EXPECT(riskseg_stream_load_model(sb, bad), RISKSEG_STATUS_IO);
    path_of(bad, "no-such-dir/x.model");
    EXPECT(riskseg_stream_save_model(sb, bad), RISKSEG_STATUS_IO);
    EXPECT(riskseg_stream_load_model(sb, NULL), RISKSEG_STATUS_NULL_POINTER);
    EXPECT(riskseg_stream_save_model(NULL, path), RISKSEG_STATUS_NULL_POINTER);
    OK(riskseg_stream_frame_index(sb, &ib));
    CHECK(ib == 4);
    step(sa, 4, W, H, a);
    step(sb, 4, W, H, b);
    CHECK(memcmp(a, b, sizeof(float) * W * H) == 0);

    /* Another size, another parameter: a mismatch. */
    riskseg_stream *small = new_stream(W2, H2, NULL);
    EXPECT(riskseg_stream_load_model(small, path), RISKSEG_STATUS_MODEL_MISMATCH);
    riskseg_params p;
    OK(riskseg_params_default(&p));
    p.beta = p.beta * 0.5f;
    riskseg_stream *other = new_stream(W, H, &p);
    EXPECT(riskseg_stream_load_model(other, path), RISKSEG_STATUS_MODEL_MISMATCH);
    CHECK(strstr(riskseg_last_error(), "beta") != NULL);

    /* Not while a frame is in flight. */
    unsigned char rgb[MAXPIX * 3];
    make_frame(0, W, H, rgb);
    OK(riskseg_stream_submit(sa, rgb, W * 3, RISKSEG_PIXEL_FORMAT_RGB8));
    EXPECT(riskseg_stream_save_model(sa, path), RISKSEG_STATUS_BUSY);
    OK(riskseg_stream_wait(sa, a, W * sizeof(float), RISKSEG_OUTPUT_TYPE_F32, NULL));

    OK(riskseg_stream_destroy(other));
    OK(riskseg_stream_destroy(small));
    OK(riskseg_stream_destroy(sb));
    OK(riskseg_stream_destroy(sa));
}

static void make_mask(unsigned w, unsigned h, unsigned char *mask) {
    for (unsigned i = 0; i < w * h; i++) mask[i] = (i % 5 == 1) ? 0xFF : 0;
    mask[0] = 1; /* any non-zero byte is known */
}

static void check_mask(void) {
    unsigned char rgb[MAXPIX * 3], mask[MAXPIX];
    float out[MAXPIX];
    uint8_t out8[MAXPIX];
    make_mask(W, H, mask);
    riskseg_stream *s = new_stream(W, H, NULL);
    riskseg_frame fr;
    OK(riskseg_frame_default(&fr));
    CHECK(fr.struct_size == sizeof(riskseg_frame) && fr.version == RISKSEG_FRAME_VERSION);
    CHECK(fr.known_mask == NULL && fr.timestamp_ns == 0);
    fr.data = rgb;
    fr.data_bytes = sizeof rgb;
    fr.stride_bytes = W * 3;
    fr.format = RISKSEG_PIXEL_FORMAT_RGB8;
    fr.known_mask = mask;
    fr.known_mask_bytes = sizeof mask;
    for (unsigned f = 0; f < 3; f++) {
        make_frame(f, W, H, rgb);
        fr.timestamp_ns = 1000000007ull * (f + 1);
        OK(riskseg_stream_submit2(s, &fr));
        riskseg_frame_info info = {sizeof(riskseg_frame_info), RISKSEG_FRAME_INFO_VERSION, 99, 0,
                                   {0}};
        if (f < 2) {
            OK(riskseg_stream_wait2(s, out, W * sizeof(float), RISKSEG_OUTPUT_TYPE_F32, &info));
            CHECK(info.sequence == f && info.timestamp_ns == fr.timestamp_ns);
            for (unsigned i = 0; i < W * H; i++) {
                if (mask[i]) CHECK(out[i] == RISKSEG_KNOWN);
                else CHECK(out[i] >= 0.0f && out[i] <= 1.0f);
            }
        } else {
            /* A refused info leaves the frame in flight. */
            riskseg_frame_info old = info;
            old.struct_size = 8;
            EXPECT(riskseg_stream_wait2(s, out8, W, RISKSEG_OUTPUT_TYPE_U8, &old),
                   RISKSEG_STATUS_STRUCT_VERSION);
            OK(riskseg_stream_wait2(s, out8, W, RISKSEG_OUTPUT_TYPE_U8, NULL));
            for (unsigned i = 0; i < W * H; i++)
                if (mask[i]) CHECK(out8[i] == 0);
        }
    }
    riskseg_frame old = fr;
    old.version = 0;
    EXPECT(riskseg_stream_submit2(s, &old), RISKSEG_STATUS_STRUCT_VERSION);
    EXPECT(riskseg_stream_submit2(s, NULL), RISKSEG_STATUS_NULL_POINTER);
    EXPECT(riskseg_frame_default(NULL), RISKSEG_STATUS_NULL_POINTER);
    /* Without a mask through the new call: no pixel is known. */
    fr.known_mask = NULL;
    OK(riskseg_stream_submit2(s, &fr));
    OK(riskseg_stream_wait2(s, out, W * sizeof(float), RISKSEG_OUTPUT_TYPE_F32, NULL));
    for (unsigned i = 0; i < W * H; i++) CHECK(out[i] >= 0.0f && out[i] <= 1.0f);
    OK(riskseg_stream_destroy(s));
}

static void check_batch(void) {
    const unsigned ws[2] = {W, W2}, hs[2] = {H, H2};
    unsigned char rgb[2][MAXPIX * 3], mask[MAXPIX];
    float out[2][MAXPIX], ref[MAXPIX];
    riskseg_stream *batched[2], *alone[2];
    riskseg_frame fr[2];
    make_mask(W2, H2, mask);
    for (int i = 0; i < 2; i++) {
        batched[i] = new_stream(ws[i], hs[i], NULL);
        alone[i] = new_stream(ws[i], hs[i], NULL);
        OK(riskseg_frame_default(&fr[i]));
        fr[i].data = rgb[i];
        fr[i].data_bytes = sizeof rgb[i];
        fr[i].stride_bytes = ws[i] * 3;
    }
    fr[1].known_mask = mask; /* one masked, one not */
    fr[1].known_mask_bytes = sizeof mask;
    const riskseg_frame *frames[2] = {&fr[0], &fr[1]};
    float *outs[2] = {out[0], out[1]};
    for (unsigned f = 0; f < 3; f++) {
        riskseg_frame_info infos[2];
        for (int i = 0; i < 2; i++) {
            make_frame(f, ws[i], hs[i], rgb[i]);
            fr[i].timestamp_ns = 10u * f + (unsigned)i;
            infos[i] = (riskseg_frame_info){sizeof(riskseg_frame_info),
                                            RISKSEG_FRAME_INFO_VERSION, 99, 0, {0}};
        }
        OK(riskseg_engine_process_batch(engine, 2, batched, frames,
                                        outs, infos));
        for (int i = 0; i < 2; i++) {
            CHECK(infos[i].sequence == f && infos[i].timestamp_ns == fr[i].timestamp_ns);
            OK(riskseg_stream_submit2(alone[i], &fr[i]));
            OK(riskseg_stream_wait2(alone[i], ref, ws[i] * sizeof(float),
                                    RISKSEG_OUTPUT_TYPE_F32, NULL));
            CHECK(memcmp(ref, out[i], sizeof(float) * ws[i] * hs[i]) == 0);
        }
        CHECK(out[1][1] == RISKSEG_KNOWN);
    }
    /* One stream twice, NULL arrays, nothing to do. */
    riskseg_stream *twice[2] = {batched[0], batched[0]};
    const riskseg_frame *same[2] = {&fr[0], &fr[0]};
    EXPECT(riskseg_engine_process_batch(engine, 2, twice, same, outs,
                                        NULL),
           RISKSEG_STATUS_INVALID_ARGUMENT);
    EXPECT(riskseg_engine_process_batch(engine, 2, NULL, frames, outs, NULL),
           RISKSEG_STATUS_NULL_POINTER);
    OK(riskseg_engine_process_batch(engine, 0, NULL, NULL, NULL, NULL));
    uint64_t index = 0;
    OK(riskseg_stream_frame_index(batched[0], &index));
    CHECK(index == 3);
    for (int i = 0; i < 2; i++) {
        OK(riskseg_stream_destroy(batched[i]));
        OK(riskseg_stream_destroy(alone[i]));
    }
}

int main(int argc, char **argv) {
    if (argc != 2) {
        fprintf(stderr, "usage: model_test DIR\n");
        return 2;
    }
    snprintf(dir, sizeof dir, "%s", argv[1]);
    OK(riskseg_engine_create(NULL, &engine));
    if (engine != NULL) {
        check_model_files();
        check_mask();
        check_batch();
        OK(riskseg_engine_destroy(engine));
    }
    for (int i = 0; i < NCODES; i++)
        if (produced[i]) printf("produced %d\n", i);
    if (failures) fprintf(stderr, "model_test: %d failures\n", failures);
    else printf("model_test: ok\n");
    return failures ? 1 : 0;
}
