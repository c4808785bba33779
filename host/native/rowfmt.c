/* rowfmt.c -- CSV rows of doubles, each value as Python's "%.9g" % value writes it.
 *
 * host/runlog.py formats its step rows through this function, a batch (up to 0.25 s of rows)
 * at a time. snprintf("%.9g") costs ~150 ns a value, most of a row's cost; the fast path
 * below gets the same text for almost every value in a fraction of that:
 *
 *   - NaN (either sign) is "nan", as Python prints it (C would print "-nan"), zero "0"/"-0",
 *     a whole number below 1e9 its digits;
 *   - otherwise D = round(|v| / 10^(X-8)) is the 9 significant digits, X the decimal exponent.
 *     The scaling is one multiplication or division by an exact power of ten (|X-8| <= 22),
 *     so its relative error is below 2^-53: 1.2e-7 on a D below 1e9. When the scaled value is
 *     within 1e-6 of a rounding tie the digits could differ from the correctly rounded ones,
 *     and snprintf (which rounds correctly, as Python does) writes the value instead; so do
 *     infinities and exponents outside the table.
 *
 * The layout is C's %g: fixed notation when -4 <= X < 9, else d.dddddddde+XX; trailing zeros
 * and a trailing point removed. tests/test_native.py compares the text with Python's on
 * special values, random values over the whole double range and near-ties. */
#include <math.h>
#include <stdint.h>
#include <stdio.h>
#include <string.h>
#include "rowfmt.h"

static const double POW10[23] = {1e0,  1e1,  1e2,  1e3,  1e4,  1e5,  1e6,  1e7,  1e8,  1e9,  1e10, 1e11,
                                 1e12, 1e13, 1e14, 1e15, 1e16, 1e17, 1e18, 1e19, 1e20, 1e21, 1e22};

/* |v| scaled to [1e8, 1e9) for the exponent x, or -1 when x is outside the exact table */
static double scaled(double a, int x)
{
    int k = 8 - x;
    if (k > 22 || k < -22) return -1.0;
    return k >= 0 ? a * POW10[k] : a / POW10[-k];
}

static size_t put_uint(char *out, uint64_t d)
{
    char tmp[20];
    size_t n = 0, i;
    do {
        tmp[n++] = (char)('0' + d % 10);
        d /= 10;
    } while (d);
    for (i = 0; i < n; i++) out[i] = tmp[n - 1 - i];
    return n;
}

/* "%.9g" of v into out (at least 32 bytes); returns the length */
static size_t format_g9(double v, char *out)
{
    size_t n = 0;
    double a, s;
    int x, i, ndig, k;
    uint64_t d;
    char dig[9];

    if (isnan(v)) {
        memcpy(out, "nan", 3);
        return 3;
    }
    if (signbit(v)) out[n++] = '-';
    a = fabs(v);
    if (a == 0.0) {
        out[n++] = '0';
        return n;
    }
    if (a < 1e9 && a == (double)(uint64_t)a) return n + put_uint(out + n, (uint64_t)a);
    if (isinf(a)) goto fallback;

    frexp(a, &x); /* a in [2^(x-1), 2^x): the decimal exponent is about (x-1) log10(2) */
    x = ((x - 1) * 1233) >> 12;  /* floor((x-1) * 0.30103): the exponent or one below it */
    s = scaled(a, x);
    if (s >= 1e9) s = scaled(a, ++x);
    else if (s >= 0.0 && s < 1e8) s = scaled(a, --x); /* not expected; cheap to make sure */
    if (s < 0.0) goto fallback;
    if (fabs(s - floor(s) - 0.5) < 1e-6) goto fallback; /* too near a tie to round it here */
    d = (uint64_t)llround(s);
    if (d >= 1000000000u) { /* 999999999.5 and up: the next power of ten */
        d /= 10;
        x++;
    }
    for (i = 8; i >= 0; i--) {
        dig[i] = (char)('0' + d % 10);
        d /= 10;
    }
    for (ndig = 9; ndig > 1 && dig[ndig - 1] == '0'; ndig--) {} /* significant digits kept */

    if (x >= -4 && x < 9) { /* fixed notation */
        if (x < 0) {
            out[n++] = '0';
            out[n++] = '.';
            for (k = 0; k < -x - 1; k++) out[n++] = '0';
            memcpy(out + n, dig, (size_t)ndig);
            n += (size_t)ndig;
        } else {
            memcpy(out + n, dig, (size_t)(x + 1));
            n += (size_t)(x + 1);
            if (ndig > x + 1) {
                out[n++] = '.';
                memcpy(out + n, dig + x + 1, (size_t)(ndig - x - 1));
                n += (size_t)(ndig - x - 1);
            }
        }
        return n;
    }
    out[n++] = dig[0]; /* exponential notation */
    if (ndig > 1) {
        out[n++] = '.';
        memcpy(out + n, dig + 1, (size_t)(ndig - 1));
        n += (size_t)(ndig - 1);
    }
    out[n++] = 'e';
    out[n++] = x < 0 ? '-' : '+';
    if (x < 0) x = -x;
    if (x < 10) out[n++] = '0';
    return n + put_uint(out + n, (uint64_t)x);

fallback:
    return (size_t)snprintf(out, 32, "%.9g", v);
}

size_t rowfmt_csv(const double *values, size_t rows, size_t cols, char *out, size_t cap)
{
    size_t n = 0, r, c;
    for (r = 0; r < rows; r++) {
        for (c = 0; c < cols; c++) {
            if (cap - n < 32) return 0; /* the caller gives 32 bytes a value */
            n += format_g9(values[r * cols + c], out + n);
            out[n++] = c + 1 < cols ? ',' : '\n';
        }
    }
    return n;
}
