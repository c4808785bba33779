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
    int row, col;
    for (row = 0; row < v->h; row++) {
        for (col = 0; col < v->w; col++) {
            float x, y, dx, dy, along, across, cov;
            plane_point(v, row, col, &x, &y);
            dx = x - p->mid_x;
            dy = y - p->mid_y;
            along = p->cos_t * dx + p->sin_t * dy;
            across = p->minus_sin_t * dx + p->cos_t * dy;
            cov = ramp(p->half_length - fabsf(along), v->inv_foot) * ramp(p->half_width - fabsf(across), v->inv_foot);
            composite(img + 3 * (row * v->w + col), cov, v->gain[(v->v0 + row) * v->frame_w + v->u0 + col], p->bgr);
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
