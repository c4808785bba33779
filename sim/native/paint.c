/* paint.c -- the software camera's per-frame painting of one robot (sim/camera.py,
 * MarkerRenderer._paint_robot): the plate and the (motion-smeared) discs composited into a
 * float32 ROI. The numpy version makes about a dozen array passes per disc and sub-pose over
 * small boxes, where numpy's per-call cost dominates; this is one pass per layer.
 *
 * Every operation is the numpy one, in float32 and in the same order (a Python float in a
 * numpy float32 expression is rounded to float32 first, NEP 50), so the pixels are the same
 * bits; tests/test_native.py compares the two on random poses. */
#include <math.h>
#include "paint.h"

/* the coverage ramp of sim/camera.py's _ramp: clamp(d * inv_foot + 0.5, 0, 1) */
static float ramp(float signed_distance, float inv_foot)
{
    float out = signed_distance * inv_foot;
    out += 0.5f;
    out = out > 0.0f ? out : 0.0f; /* np.maximum(out, 0) */
    return out < 1.0f ? out : 1.0f; /* np.minimum(out, 1) */
}

/* the floor-plane point of a ROI pixel (the frame-wide arrays of MarkerRenderer._plane_f32) */
static void plane_point(const paint_view_t *v, int row, int col, float *x, float *y)
{
    int i = (v->v0 + row) * v->frame_w + (v->u0 + col);
    *x = v->plane_x[i];
    *y = v->plane_y[i];
}

/* img = img (1 - cov) + cov (bgr gain), per channel (MarkerRenderer._composite) */
static void composite(float *px, float cov, float gain, const float *bgr)
{
    int ch;
    for (ch = 0; ch < 3; ch++) {
        px[ch] *= 1.0f - cov;
        px[ch] += cov * (bgr[ch] * gain);
    }
}

void paint_plate(const paint_view_t *v, float *img, const paint_plate_t *p)
{
    /* the structs' fields in locals: img's stores could alias them, which would make the
     * compiler reload every field for every pixel */
    const float mid_x = p->mid_x, mid_y = p->mid_y, cos_t = p->cos_t, sin_t = p->sin_t;
    const float minus_sin_t = p->minus_sin_t, half_length = p->half_length, half_width = p->half_width;
    const float inv_foot = v->inv_foot;
    const float bgr[3] = {p->bgr[0], p->bgr[1], p->bgr[2]};
    const int w = v->w;
    int row, col;
    for (row = 0; row < v->h; row++) {
        const int frame_row = (v->v0 + row) * v->frame_w + v->u0;
        const float *px_x = v->plane_x + frame_row, *px_y = v->plane_y + frame_row, *gain = v->gain + frame_row;
        float *out = img + 3 * row * w;
        for (col = 0; col < w; col++) {
            const float dx = px_x[col] - mid_x, dy = px_y[col] - mid_y;
            const float along = cos_t * dx + sin_t * dy;
            const float across = minus_sin_t * dx + cos_t * dy;
            const float cov = ramp(half_length - fabsf(along), inv_foot) * ramp(half_width - fabsf(across), inv_foot);
            /* cov 0 leaves the pixel's bits as they are (x (1 - 0) + 0 (bgr gain) = x): most of
             * the ROI is outside the plate */
            if (cov != 0.0f)
                composite(out + 3 * col, cov, gain[col], bgr);
        }
    }
}

void paint_disc(const paint_view_t *v, float *img, const paint_disc_t *d, const float *centres_x,
                const float *centres_y, int n_poses)
{
    int row, col, k;
    for (row = d->bv0; row < d->bv1; row++) {
        for (col = d->bu0; col < d->bu1; col++) {
            float x, y, cov = 0.0f;
            plane_point(v, row, col, &x, &y);
            for (k = 0; k < n_poses; k++) {
                float c = ramp(d->radius - hypotf(x - centres_x[k], y - centres_y[k]), v->inv_foot);
                cov = k == 0 ? c : cov + c;
            }
            cov = cov / (float)n_poses; /* coverage averaged over the exposure */
            composite(img + 3 * (row * v->w + col), cov, v->gain[(v->v0 + row) * v->frame_w + v->u0 + col], d->bgr);
        }
    }
}
