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
    /* in, per frame */
    double pred_u_px, pred_v_px; /* predicted centre (pixels of the image passed) */
    double extra_px;             /* the box grown by this (a hidden disc: _measure_window's extra) */
    double r_px;                 /* disc radius sizing the box (geometry or learned); <= 0: unknown */
    double exp_area_px;          /* area the geometry expects; <= 0: none */
    int32_t measure_colour;      /* 1: measure patch and background colours (and k); 0: use k */
    float k[4];                  /* the soft-centroid projection (in/out) */
    /* in, per tracker */
    int32_t colour;              /* index into the colour boxes */
    double area_lo, area_hi;     /* area / expected: full confidence inside (also the common-case test) */
    double limit_lo, limit_hi;   /* ... zero confidence outside */
    /* out */
    int32_t status;
    int32_t x0, y0, x1, y1;      /* the patch's box [x0, x1) x [y0, y1) */
    int32_t bx, by, bw, bh;      /* blob box in box pixels */
    double u_px, v_px, area_px;
    double quality;              /* shape quality (round, filled, not cut by the border) */
    double confidence;           /* min(quality, area against the expected area) */
    double patch_bgr[3];         /* mean blob colour, when measured */
} window_patch_t;

/* What the tracker knows beyond the pixels: geometry, configuration (set once) and what was
 * learned of the target (set when it changes). window_track() then does all of
 * MarkerTracker._measure_window in one call: sizes from the scale map, the window, the patches,
 * their confidences (shape, expected area, learned area and colour) and the result (spacing,
 * jump from the prediction, one-disc choice). */
typedef struct {
    /* the tracker's buffers (set by host/vision/native_window.py) */
    const colour_box_t *colours;
    int32_t ncolours;
    uint8_t *lut;
    window_patch_t *patches;
    uint8_t *masks;
    int32_t mask_cap;
    int32_t window[4];         /* out: x0, y0, x1, y1 */
    const double *grid;        /* metres per pixel on a coarse grid (ScaleMap), 0: unknown; NULL: no model */
    int32_t grid_rows, grid_cols;
    double grid_step_px;
    double ox_px, oy_px;       /* the search region's origin in the frame (grid look-ups) */
    double radius_m[2];
    double spacing_m;
    int32_t two;               /* a two-disc marker */
    int32_t transform_fma;     /* cv2.transform's rounding: 1 fused multiply-adds (its AVX2 build), 0 plain */
    double accept_confidence, tentative_confidence, max_jump_px;
    double spacing_tolerance, spacing_limit; /* the limit for the geometry's or the learned spacing */
    double learned_area_lo, learned_area_hi, chroma_limit, brightness_lo, brightness_hi;
    /* what was learned (MarkerTracker._sync_native) */
    int32_t models_known;      /* track.models is not None */
    int32_t has_model[2];
    double model_area_ratio[2];
    double model_bgr[2][3];
    double spacing_px;         /* learned disc spacing; 0: none */
    /* out */
    int32_t result;            /* RES_* */
    double confidence;
    double centre_u_px, centre_v_px;
} track_ctx_t;

enum {
    RES_NONE = 0,   /* nothing found (None) */
    RES_TWO = 1,    /* both discs (or the single-colour target: patch 0) */
    RES_FRONT = 2,  /* one disc: the front (patch 0) */
    RES_REAR = 3,   /* one disc: the rear (patch 1) */
    RES_PYTHON = 4  /* a patch needs Python (status WIN_GENERAL / WIN_ERROR): confidences of the others are set */
};

/* The tracking window of n (1 or 2) patches (ctx->patches) of one BGR frame (rows of `stride`
 * bytes) around their predictions, grown by margin_px, as MarkerTracker._measure_window lays it
 * out (ctx->window), each patch in its own box against ctx->ncolours (<= 4) colour boxes through
 * ctx->lut (32768 bytes, zeroed when the boxes change; see window.c); ctx->masks holds
 * n * ctx->mask_cap bytes, patch i's mask (0/255, row-major, box-sized) at i * mask_cap. Returns
 * the number of patches measured (status WIN_MEASURED), -1 when the window is too small (no
 * measurement), -2 when the call cannot do it (the caller measures with OpenCV). The result is
 * in ctx. (Few arguments: each costs the caller's cffi conversion, cold, in the loop.) */
int32_t window_track(const uint8_t *img, int32_t width, int32_t height, int64_t stride, track_ctx_t *ctx,
                     int32_t n, double margin_px);
/* cv2.resize(INTER_NEAREST) of the region [x0, x0+sw) x [y0, y0+sh) to dw x dh, then per colour box
 * (n <= 4, same lut) the inRange mask (0/255) at masks + i * dw * dh. Returns the pixels inside any
 * box, -1 when the sizes are beyond this function. */
int64_t subsample_masks(const uint8_t *img, int64_t stride, int32_t x0, int32_t y0, int32_t sw, int32_t sh,
                        int32_t dw, int32_t dh, const colour_box_t *colours, int32_t n, uint8_t *lut,
                        uint8_t *masks);

/* The blobs of a w x h 0/255 mask as findContours(RETR_EXTERNAL) + boundingRect + countNonZero
 * (tracker.py's _blobs) give them: (x, y, w, h, count) rows in out; -1 when OpenCV must decide
 * (a blob maybe inside another's hole, too many blobs). */
int32_t mask_blobs(const uint8_t *m, int32_t w, int32_t h, int32_t *out, int32_t max_out);

/* cv2.transform of n BGR pixels with the 1x4 matrix k to 8 bits, fused (1) or plain (0): what the
 * soft centroid weighs pixels with; host/vision/native_window.py asks OpenCV which one it does. */
void window_transform(const uint8_t *bgr, int64_t n, const float *k, int32_t fma, uint8_t *out);

/* OpenCV's 8-bit BGR -> HSV (H 0..179) of n pixels: for the exhaustive test against cv2.cvtColor. */
void window_bgr2hsv(const uint8_t *bgr, uint8_t *hsv, int64_t n);
#endif
