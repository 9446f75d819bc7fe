/* Times tiltlog_filter_step: reads "gyro tilt new" lines from stdin into arrays, then runs the whole
 * log through the filter REPEAT times per run and prints ns per step for each of RUNS runs.
 * POSIX clock_gettime (the bench only; the generated filter itself needs nothing but <math.h>). */
#define _POSIX_C_SOURCE 199309L
#include <stdio.h>
#include <stdlib.h>
#include <time.h>
#include "tiltlog_filter.h"

#ifndef REAL
#define REAL double
#endif

int main(int argc, char **argv)
{
    int runs = argc > 1 ? atoi(argv[1]) : 7, repeat = argc > 2 ? atoi(argv[2]) : 5;
    size_t cap = 1 << 16, n = 0, i;
    REAL *g = malloc(cap * sizeof *g), *t = malloc(cap * sizeof *t);
    int *nw = malloc(cap * sizeof *nw);
    double a, b, sink = 0.0;
    int k, r, m;
    while (scanf("%lf %lf %d", &a, &b, &m) == 3) {
        if (n == cap) { cap *= 2; g = realloc(g, cap * sizeof *g); t = realloc(t, cap * sizeof *t); nw = realloc(nw, cap * sizeof *nw); }
        g[n] = (REAL)a; t[n] = (REAL)b; nw[n] = m; ++n;
    }
    for (r = 0; r < runs; ++r) {
        struct timespec t0, t1;
        tiltlog_filter f;
        clock_gettime(CLOCK_MONOTONIC, &t0);
        for (k = 0; k < repeat; ++k) {
            tiltlog_filter_init(&f);
            for (i = 0; i < n; ++i) sink += tiltlog_filter_step(&f, g[i], t[i], nw[i]);
        }
        clock_gettime(CLOCK_MONOTONIC, &t1);
        printf("%.3f\n", ((t1.tv_sec - t0.tv_sec) * 1e9 + (t1.tv_nsec - t0.tv_nsec)) / (double)(n * repeat));
    }
    fprintf(stderr, "checksum %g\n", sink);
    return 0;
}
