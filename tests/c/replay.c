/* Test bench for `tiltlog export`: replays `fuse --inputs` columns through the generated filter.
 * stdin: lines "gyro_dps tilt_deg tilt_new" (whitespace separated); stdout: one estimate per line (%.17g).
 * First output line: sizeof(tiltlog_filter). Compile with -DREAL=float for a float export. */
#include <stdio.h>
#include "tiltlog_filter.h"

#ifndef REAL
#define REAL double
#endif

int main(void)
{
    tiltlog_filter f;
    double g, t;
    int n;
    printf("%lu\n", (unsigned long)sizeof(tiltlog_filter));
    tiltlog_filter_init(&f);
    while (scanf("%lf %lf %d", &g, &t, &n) == 3) {
        REAL out = tiltlog_filter_step(&f, (REAL)g, (REAL)t, n);
        printf("%.17g\n", (double)out);
    }
    return 0;
}
