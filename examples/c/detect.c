/* Detects cars in KITTI velodyne sweeps through the C API, one line per box:
 *
 *     <frame file> <x> <y> <yaw> <w> <l> <score>
 *
 * with every number printed to round-trip exactly, so that tools/compare_c_example.py
 * can hold the output to `pixor detect`'s JSON bit for bit.
 *
 *     cc examples/c/detect.c -I crates/pixor-capi/include -L target/debug -lpixor_capi -o detect
 *     LD_LIBRARY_PATH=target/debug ./detect models/pixor-sim.onnx 2 tests/data/sample.bin
 */
#include <stdio.h>
#include <stdlib.h>

#include "pixor.h"

/* A sweep's points as the file holds them (x, y, z, reflectance as little-endian f32);
 * NULL with a message on stderr when it cannot be read. */
static float *read_sweep(const char *path, size_t *n_points) {
    FILE *file = fopen(path, "rb");
    if (file == NULL) {
        perror(path);
        return NULL;
    }
    float *points = NULL;
    if (fseek(file, 0, SEEK_END) != 0) goto fail;
    long size = ftell(file);
    if (size < 0 || fseek(file, 0, SEEK_SET) != 0) goto fail;
    if (size % 16 != 0) {
        fprintf(stderr, "%s: %ld bytes is not a whole number of 16-byte points\n", path, size);
        fclose(file);
        return NULL;
    }
    *n_points = (size_t)size / 16;
    points = malloc(size > 0 ? (size_t)size : 1);
    if (points == NULL || fread(points, 16, *n_points, file) != *n_points) goto fail;
    fclose(file);
    return points;
fail:
    perror(path);
    free(points);
    fclose(file);
    return NULL;
}

int main(int argc, char **argv) {
    if (argc < 4) {
        fprintf(stderr, "usage: %s MODEL THREADS SWEEP.bin...\n", argv[0]);
        return 2;
    }
    PixorOptions options = pixor_options_default();
    options.threads = (uint32_t)atoi(argv[2]);
    PixorDetector *detector = NULL;
    if (pixor_detector_load(argv[1], &options, &detector) != PIXOR_OK) {
        fprintf(stderr, "pixor: %s\n", pixor_last_error());
        return 1;
    }
    /* Deliberately small, to show the growth a caller does when a frame has more cars. */
    size_t capacity = 4;
    PixorBox *boxes = malloc(capacity * sizeof *boxes);
    int failed = 0;
    for (int i = 3; i < argc && boxes != NULL; i++) {
        size_t n_points = 0;
        float *points = read_sweep(argv[i], &n_points);
        if (points == NULL) {
            failed = 1;
            continue; /* a bad frame does not stop the batch */
        }
        size_t found = 0;
        PixorStatus status = pixor_detect(detector, points, n_points, boxes, capacity, &found);
        free(points);
        if (status == PIXOR_ERROR_BUFFER_TOO_SMALL) {
            PixorBox *larger = realloc(boxes, found * sizeof *boxes);
            if (larger == NULL) {
                fprintf(stderr, "pixor: out of memory for %zu boxes\n", found);
                failed = 1;
                break;
            }
            boxes = larger;
            capacity = found;
            status = pixor_detector_copy_boxes(detector, boxes, capacity, &found);
        }
        if (status != PIXOR_OK) {
            fprintf(stderr, "pixor: %s: %s\n", argv[i], pixor_last_error());
            failed = 1;
            continue;
        }
        for (size_t b = 0; b < found; b++) {
            printf("%s %.17g %.17g %.17g %.17g %.17g %.9g\n", argv[i], boxes[b].x, boxes[b].y,
                   boxes[b].yaw, boxes[b].w, boxes[b].l, (double)boxes[b].score);
        }
    }
    if (boxes == NULL) {
        fprintf(stderr, "pixor: out of memory for the boxes\n");
        failed = 1;
    }
    free(boxes);
    pixor_detector_free(detector);
    return failed;
}
