/*
 * detect: runs riskseg on the frames of a PPM file and writes one
 * probability map (PGM, 255 = certainly an obstacle) per frame.
 *
 *   detect [options] frames.ppm outdir
 *     --format rgb|bgr|rgba|bgra  layout handed to riskseg (default rgb)
 *     --pad N                     extra bytes at the end of every input and
 *                                 output row (default 0)
 *     --bootstrap N               bootstrap frames (default: the library's)
 *     --sync                      riskseg_stream_process_n per frame instead
 *                                 of submit_n / read next frame / wait_n
 *     --device NAME               device whose name contains NAME
 *     --validation                Khronos validation; fail on any error
 *
 * A PPM file may hold several binary (P6) images back to back; all must
 * have the size of the first. examples/c/frames.ppm is a small fixture.
 *
 * Build against an installed riskseg (scripts/install.sh PREFIX):
 *   cc examples/c/detect.c $(pkg-config --cflags --libs riskseg) -o detect
 * or in the build tree (docs/c-api.md, "Building and linking").
 */

#include <errno.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "riskseg.h"

/* Prints the failed call, its status and the detail, and jumps to cleanup. */
#define CHECK(call)                                                                   \
    do {                                                                              \
        riskseg_status check_status_ = (call);                                        \
        if (check_status_ != RISKSEG_STATUS_OK) {                                     \
            fprintf(stderr, "detect: %s: %s: %s\n", #call,                            \
                    riskseg_status_str(check_status_), riskseg_last_error());         \
            goto done;                                                                \
        }                                                                             \
    } while (0)

/* Skips whitespace and '#' comments in a PPM header. */
static int skip_space(FILE *f) {
    int c;
    for (;;) {
        c = fgetc(f);
        if (c == '#') {
            while (c != '\n' && c != EOF) c = fgetc(f);
        } else if (c != ' ' && c != '\t' && c != '\n' && c != '\r') {
            return c;
        }
    }
}

static int read_number(FILE *f, unsigned *value) {
    int c = skip_space(f);
    unsigned v = 0;
    if (c < '0' || c > '9') return -1;
    while (c >= '0' && c <= '9') {
        if (v > 100000) return -1;
        v = v * 10 + (unsigned)(c - '0');
        c = fgetc(f);
    }
    /* exactly one whitespace character ends the number (it was consumed) */
    *value = v;
    return 0;
}

/* Reads the next P6 image into rgb (w*h*3 bytes, allocated on the first
 * call). Returns 1 for a frame, 0 at the end of the file, -1 on error. */
static int read_ppm(FILE *f, unsigned *w, unsigned *h, unsigned char **rgb) {
    unsigned fw, fh, maxval;
    int c = skip_space(f);
    if (c == EOF) return 0;
    if (c != 'P' || fgetc(f) != '6') return -1;
    if (read_number(f, &fw) || read_number(f, &fh) || read_number(f, &maxval)) return -1;
    if (fw == 0 || fh == 0 || maxval != 255) return -1;
    if (*rgb == NULL) {
        *w = fw;
        *h = fh;
        *rgb = malloc((size_t)fw * fh * 3);
        if (*rgb == NULL) return -1;
    } else if (fw != *w || fh != *h) {
        return -1;
    }
    return fread(*rgb, 3, (size_t)fw * fh, f) == (size_t)fw * fh ? 1 : -1;
}

struct layout {
    const char *name;
    riskseg_pixel_format format;
    int bytes;      /* per pixel */
    int r, g, b, a; /* channel offsets; a < 0: none */
};

static const struct layout LAYOUTS[] = {
    {"rgb", RISKSEG_PIXEL_FORMAT_RGB8, 3, 0, 1, 2, -1},
    {"bgr", RISKSEG_PIXEL_FORMAT_BGR8, 3, 2, 1, 0, -1},
    {"rgba", RISKSEG_PIXEL_FORMAT_RGBA8, 4, 0, 1, 2, 3},
    {"bgra", RISKSEG_PIXEL_FORMAT_BGRA8, 4, 2, 1, 0, 3},
};

/* Converts tight RGB into the chosen layout with `stride` bytes per row. */
static void convert(const unsigned char *rgb, unsigned w, unsigned h, const struct layout *l,
                    size_t stride, unsigned char *dst) {
    for (unsigned y = 0; y < h; y++) {
        unsigned char *row = dst + y * stride;
        for (unsigned x = 0; x < w; x++) {
            const unsigned char *s = rgb + ((size_t)y * w + x) * 3;
            unsigned char *d = row + (size_t)x * l->bytes;
            d[l->r] = s[0];
            d[l->g] = s[1];
            d[l->b] = s[2];
            if (l->a >= 0) d[l->a] = 0x7f; /* ignored by riskseg */
        }
    }
}

static int write_pgm(const char *dir, unsigned index, const unsigned char *p, unsigned w,
                     unsigned h, size_t stride) {
    char path[4096];
    snprintf(path, sizeof path, "%s/prob_%03u.pgm", dir, index);
    FILE *f = fopen(path, "wb");
    if (f == NULL) {
        fprintf(stderr, "detect: %s: %s\n", path, strerror(errno));
        return -1;
    }
    fprintf(f, "P5\n%u %u\n255\n", w, h);
    for (unsigned y = 0; y < h; y++) fwrite(p + y * stride, 1, w, f);
    return fclose(f) == 0 ? 0 : -1;
}

static int usage(void) {
    fprintf(stderr,
            "usage: detect [--format rgb|bgr|rgba|bgra] [--pad N] [--bootstrap N] [--sync]\n"
            "              [--device NAME] [--validation] frames.ppm outdir\n");
    return 2;
}

int main(int argc, char **argv) {
    const struct layout *layout = &LAYOUTS[0];
    size_t pad = 0;
    long bootstrap = -1;
    int sync = 0, validation = 0;
    const char *device = NULL, *input = NULL, *outdir = NULL;
    for (int i = 1; i < argc; i++) {
        if (!strcmp(argv[i], "--format") && i + 1 < argc) {
            const char *name = argv[++i];
            layout = NULL;
            for (size_t k = 0; k < sizeof LAYOUTS / sizeof LAYOUTS[0]; k++)
                if (!strcmp(name, LAYOUTS[k].name)) layout = &LAYOUTS[k];
            if (layout == NULL) return usage();
        } else if (!strcmp(argv[i], "--pad") && i + 1 < argc) {
            pad = strtoul(argv[++i], NULL, 10);
        } else if (!strcmp(argv[i], "--bootstrap") && i + 1 < argc) {
            bootstrap = strtol(argv[++i], NULL, 10);
        } else if (!strcmp(argv[i], "--sync")) {
            sync = 1;
        } else if (!strcmp(argv[i], "--device") && i + 1 < argc) {
            device = argv[++i];
        } else if (!strcmp(argv[i], "--validation")) {
            validation = 1;
        } else if (argv[i][0] == '-') {
            return usage();
        } else if (input == NULL) {
            input = argv[i];
        } else if (outdir == NULL) {
            outdir = argv[i];
        } else {
            return usage();
        }
    }
    if (input == NULL || outdir == NULL) return usage();

    int rc = 1;
    FILE *f = NULL;
    unsigned w = 0, h = 0, frames = 0;
    unsigned char *rgb = NULL, *staged = NULL, *prob = NULL;
    riskseg_engine *engine = NULL;
    riskseg_stream *stream = NULL;

    f = fopen(input, "rb");
    if (f == NULL) {
        fprintf(stderr, "detect: %s: %s\n", input, strerror(errno));
        return 1;
    }
    int got = read_ppm(f, &w, &h, &rgb);
    if (got != 1) {
        fprintf(stderr, "detect: %s: no P6 frame with maxval 255\n", input);
        goto done;
    }
    size_t stride = (size_t)w * layout->bytes + pad, out_stride = (size_t)w + pad;
    staged = malloc(stride * h);
    prob = malloc(out_stride * h);
    if (staged == NULL || prob == NULL) goto done;

    riskseg_engine_config config;
    CHECK(riskseg_engine_config_default(&config));
    config.device_name = device;
    config.validation = validation;
    config.sync_validation = validation;
    CHECK(riskseg_engine_create(&config, &engine));
    const char *name = NULL;
    CHECK(riskseg_engine_device_name(engine, &name));
    printf("riskseg %s on %s, %ux%u, input %s\n", riskseg_version(), name, w, h, layout->name);

    riskseg_params params;
    CHECK(riskseg_params_default(&params));
    if (bootstrap >= 0) params.bootstrap_frames = (uint32_t)bootstrap;
    CHECK(riskseg_stream_create(engine, w, h, &params, &stream));

    riskseg_timings t;
    convert(rgb, w, h, layout, stride, staged);
    while (got == 1) {
        if (sync) {
            CHECK(riskseg_stream_process_n(stream, staged, stride * h, stride, layout->format,
                                           prob, out_stride * h, out_stride,
                                           RISKSEG_OUTPUT_TYPE_U8, &t));
            got = read_ppm(f, &w, &h, &rgb);
            if (got == 1) convert(rgb, w, h, layout, stride, staged);
        } else {
            /* The frame is copied by submit: read and convert the next one
             * while the device works on this one. */
            CHECK(riskseg_stream_submit_n(stream, staged, stride * h, stride, layout->format));
            got = read_ppm(f, &w, &h, &rgb);
            if (got == 1) convert(rgb, w, h, layout, stride, staged);
            CHECK(riskseg_stream_wait_n(stream, prob, out_stride * h, out_stride,
                                        RISKSEG_OUTPUT_TYPE_U8, &t));
        }
        if (write_pgm(outdir, frames, prob, w, h, out_stride)) goto done;
        if (t.available)
            printf("frame %3u: %.3f ms (edges %.3f, classify %.3f, anneal %.3f, learn %.3f)\n",
                   frames, t.total_ms, t.edges_ms, t.classify_ms, t.anneal_ms, t.learn_ms);
        else
            printf("frame %3u\n", frames);
        frames++;
    }
    if (got < 0) {
        fprintf(stderr, "detect: %s: frame %u is not a P6 frame of %ux%u\n", input, frames, w, h);
        goto done;
    }
    size_t errors = 0;
    CHECK(riskseg_engine_take_validation_errors(engine, &errors));
    if (errors > 0) {
        fprintf(stderr, "detect: %zu validation errors:\n%s\n", errors, riskseg_last_error());
        goto done;
    }
    printf("%u frames written to %s\n", frames, outdir);
    rc = 0;

done:
    /* Destroying NULL is a no-op, so cleanup needs no flags. */
    riskseg_stream_destroy(stream);
    riskseg_engine_destroy(engine);
    free(prob);
    free(staged);
    free(rgb);
    fclose(f);
    return rc;
}
