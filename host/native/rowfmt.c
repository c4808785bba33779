/* rowfmt.c -- CSV rows of doubles as Python's "%.9g" % value writes them.
 *
 * host/runlog.py formats its step rows on a writer thread through this function: cffi
 * releases the GIL for the call, so the formatting runs beside the control loop instead of
 * inside its step. glibc's printf rounds correctly, as Python's float formatting does; the
 * one difference (a NaN with the sign bit set prints "-nan" in C, "nan" in Python) is
 * handled here. tests/test_native.py compares the two on random and special values. */
#include <math.h>
#include <stdio.h>
#include <string.h>
#include "rowfmt.h"

size_t rowfmt_csv(const double *values, size_t rows, size_t cols, char *out, size_t cap)
{
    size_t n = 0, r, c;
    for (r = 0; r < rows; r++) {
        for (c = 0; c < cols; c++) {
            double v = values[r * cols + c];
            int k;
            if (cap - n < 32) return 0; /* the caller gives 32 bytes a value */
            if (isnan(v)) {
                memcpy(out + n, "nan", 3);
                k = 3;
            } else {
                k = snprintf(out + n, cap - n, "%.9g", v);
            }
            n += (size_t)k;
            out[n++] = c + 1 < cols ? ',' : '\n';
        }
    }
    return n;
}
