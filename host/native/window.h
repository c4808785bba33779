/* window.h -- see window.c. */
#ifndef WINDOW_H
#define WINDOW_H
#include <stdint.h>

/* An inclusive colour box: OpenCV's 8-bit HSV (H 0..179) or plain BGR. */
typedef struct {
    uint8_t lo[3], hi[3];
    uint8_t hsv;   /* 1: HSV box, 0: BGR box */
    uint8_t wraps; /* HSV hue range through 0 (lo[0] > hi[0]) */
    /* filled by colour_prepare(): per V, the range of max - min whose S is inside the box (empty
     * when V is outside): the S and V tests in one look-up, H only for pixels that pass them */
    uint8_t dlo[256], dhi[256];
} colour_box_t;

/* Fills dlo/dhi from lo/hi (call after setting them). */
void colour_prepare(colour_box_t *c);

enum {
    WIN_ERROR = -1,      /* box outside the frame or larger than the mask buffer: use the Python path */
    WIN_EMPTY = 0,       /* no pixel of the colour in the box */
    WIN_MEASURED = 1,    /* one disc-sized blob: centroid, area (and colours) measured */
    WIN_GENERAL = 2,     /* not the common case: the mask is in the buffer, the caller separates blobs */
    WIN_NO_CONTRAST = 3, /* patch and background colours < 10 DN apart, or no background ring */
    WIN_NO_WEIGHT = 4    /* the soft weights sum to zero */
};

typedef struct {
    /* in: the patch's box [x0, x1) x [y0, y1) in frame pixels, its colour, the common-case test */
    int32_t x0, y0, x1, y1;
    int32_t colour;          /* index into the colour boxes */
    double r_px;             /* expected disc radius in pixels; <= 0: never the common case */
    double area_lo, area_hi; /* (pi/4 * box) / (pi r^2) inside these: the common case */
    int32_t measure_colour;  /* 1: measure patch and background colours (and k); 0: use k */
    float k[4];              /* the soft-centroid projection (in/out) */
    /* out */
    int32_t status;
    int32_t bx, by, bw, bh;  /* blob box in box pixels */
    double u_px, v_px, area_px;
    double patch_bgr[3];     /* mean blob colour, when measured */
} window_patch_t;

/* Measures n patches of one BGR frame (rows of `stride` bytes) against ncolours (<= 4) colour
 * boxes through `lut` (32768 bytes, zeroed when the boxes change; see window.c); `masks` holds
 * n * mask_cap bytes, patch i's w x h mask (0/255, row-major) at i * mask_cap. Returns the number
 * of patches measured (status WIN_MEASURED). */
int32_t window_measure(const uint8_t *img, int32_t width, int32_t height, int64_t stride,
                       const colour_box_t *colours, int32_t ncolours, uint8_t *lut,
                       window_patch_t *patches, int32_t n, uint8_t *masks, int32_t mask_cap);

/* cv2.resize(INTER_NEAREST) of the region [x0, x0+sw) x [y0, y0+sh) to dw x dh, then per colour box
 * (n <= 4, same lut) the inRange mask (0/255) at masks + i * dw * dh. Returns the pixels inside any
 * box, -1 when the sizes are beyond this function. */
int64_t subsample_masks(const uint8_t *img, int64_t stride, int32_t x0, int32_t y0, int32_t sw, int32_t sh,
                        int32_t dw, int32_t dh, const colour_box_t *colours, int32_t n, uint8_t *lut,
                        uint8_t *masks);

/* OpenCV's 8-bit BGR -> HSV (H 0..179) of n pixels: for the exhaustive test against cv2.cvtColor. */
void window_bgr2hsv(const uint8_t *bgr, uint8_t *hsv, int64_t n);
#endif
