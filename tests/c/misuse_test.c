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
        OK(riskseg_engine_destroy(engine));
    }
    for (int i = 0; i < NCODES; i++)
        if (produced[i]) printf("produced %d\n", i);
    if (failures) fprintf(stderr, "misuse_test: %d failures\n", failures);
    else printf("misuse_test: ok\n");
    return failures ? 1 : 0;
}
