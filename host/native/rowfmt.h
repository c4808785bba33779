/* rowfmt.h -- see rowfmt.c. */
#ifndef ROWFMT_H
#define ROWFMT_H
#include <stddef.h>
/* rows x cols doubles (row-major) as CSV lines into out (cap >= 32 * rows * cols);
 * returns the bytes written, 0 if out was too small. */
size_t rowfmt_csv(const double *values, size_t rows, size_t cols, char *out, size_t cap);
#endif
