/* window.c -- the colour tracker's per-frame pixel work in one call (host/vision/tracker.py).
 *
 * In the loop the tracker runs cold (between frames the renderer, the estimator and the
 * controller evict its code and data), where each small OpenCV call from Python costs 5-15 us
 * however few pixels it touches. This file does what those calls do on a tracking window --
 * BGR -> HSV, the colour box, the blob's bounding box, the soft centroid's colour means,
 * projection and moments -- in one pass per patch, and the acquisition's nearest-neighbour
 * subsample + HSV + colour boxes in one pass over the frame.
 *
 * It computes exactly what the OpenCV calls of the Python path compute (that path stays, as the
 * reference and the fallback when this is not built):
 *  - HSV as OpenCV's 8-bit RGB2HSV_b (color_hsv.simd.hpp): integer arithmetic with two division
 *    tables rounded by cvRound; tests/vision/test_vision_native.py compares all 2^24 colours;
 *  - cv2.mean(img, mask) = the integer sum times (1.0 / count);
 *  - cv2.transform with a 1x4 float matrix on 8UC3 = saturate_cast<uchar>(m0*b + m1*g + m2*r + m3)
 *    in float (cvRound: round half to even), left to right. OpenCV's build for AVX2 CPUs
 *    contracts that to fma(m2, r, fma(m0, b, m1*g)) + m3 (the only order of the fused forms
 *    that matched cv2 on all of 3 x 10^7 random pixels), its baseline build does not: which one
 *    this CPU runs is asked of OpenCV once (native_window.py) and set in transform_fma. The
 *    file is compiled -ffp-contract=off, so the fused form is only where it is written;
 *  - cv2.moments of an 8-bit image = exact integer sums;
 *  - cv2.resize(INTER_NEAREST): source index min(floor(i * (1 / (dst / src))), src - 1).
 * The support ellipse of the soft centroid is analytic here and in Python alike.
 */
#include <math.h>
#include <stddef.h>
#include <stdint.h>
#include <string.h>
#include "window.h"

#define HSV_SHIFT 12
#define WIN_PI 3.141592653589793 /* math.pi, the same double */

static int sdiv_table[256], hdiv_table180[256];

/* As OpenCV's TablesSingleton: saturate_cast<int>(double) is cvRound (round half to even). */
__attribute__((constructor)) static void window_init_tables(void)
{
    int i;
    sdiv_table[0] = hdiv_table180[0] = 0;
    for (i = 1; i < 256; i++) {
        sdiv_table[i] = (int)lrint((255 << HSV_SHIFT) / (1. * i));
        hdiv_table180[i] = (int)lrint((180 << HSV_SHIFT) / (6. * i));
    }
}

static inline void bgr2hsv(int b, int g, int r, int *ph, int *ps, int *pv)
{
    int v = b, vmin = b, diff, vr, vg, h, s;
    if (g > v) v = g;
    if (r > v) v = r;
    if (g < vmin) vmin = g;
    if (r < vmin) vmin = r;
    diff = v - vmin;
    vr = v == r ? -1 : 0;
    vg = v == g ? -1 : 0;
    s = (diff * sdiv_table[v] + (1 << (HSV_SHIFT - 1))) >> HSV_SHIFT;
    h = (vr & (g - b)) + (~vr & ((vg & (b - r + 2 * diff)) + ((~vg) & (r - g + 4 * diff))));
    h = (h * hdiv_table180[diff] + (1 << (HSV_SHIFT - 1))) >> HSV_SHIFT;
    h += h < 0 ? 180 : 0;
    *ph = h < 0 ? 0 : (h > 255 ? 255 : h);
    *ps = s;
    *pv = v;
}

void window_bgr2hsv(const uint8_t *bgr, uint8_t *hsv, int64_t n)
{
    int64_t i;
    for (i = 0; i < n; i++) {
        int h, s, v;
        bgr2hsv(bgr[3 * i], bgr[3 * i + 1], bgr[3 * i + 2], &h, &s, &v);
        hsv[3 * i] = (uint8_t)h;
        hsv[3 * i + 1] = (uint8_t)s;
        hsv[3 * i + 2] = (uint8_t)v;
    }
}

void colour_prepare(colour_box_t *c)
{
    int v, d;
    for (v = 0; v < 256; v++) {
        int lo = -1, hi = -1;
        if (v >= c->lo[2] && v <= c->hi[2]) {
            for (d = 0; d <= v; d++) { /* S grows with max - min at a given V: one interval */
                int s = (d * sdiv_table[v] + (1 << (HSV_SHIFT - 1))) >> HSV_SHIFT;
                if (s >= c->lo[1] && s <= c->hi[1]) {
                    if (lo < 0) lo = d;
                    hi = d;
                }
            }
        }
        if (lo < 0) /* none: an empty range (dlo > dhi) */
            c->dlo[v] = 1, c->dhi[v] = 0;
        else
            c->dlo[v] = (uint8_t)lo, c->dhi[v] = (uint8_t)hi;
    }
}

/* S and V inside the box: max - min within [dlo, dhi] of this V (one unsigned compare). */
static inline int sv_inside(int v, int diff, const colour_box_t *c)
{
    return (unsigned)(diff - c->dlo[v]) <= (unsigned)(c->dhi[v] - c->dlo[v]) && c->dlo[v] <= c->dhi[v];
}

/* OpenCV's hue of a pixel whose max is v and max - min is diff. */
static inline int hue(int b, int g, int r, int v, int diff)
{
    int vr = v == r ? -1 : 0, vg = v == g ? -1 : 0, h;
    h = (vr & (g - b)) + (~vr & ((vg & (b - r + 2 * diff)) + ((~vg) & (r - g + 4 * diff))));
    h = (h * hdiv_table180[diff] + (1 << (HSV_SHIFT - 1))) >> HSV_SHIFT;
    return h + (h < 0 ? 180 : 0);
}

static inline int hue_inside(int h, const colour_box_t *c)
{
    if (c->wraps)
        return (h >= c->lo[0] && h <= 179) || h <= c->hi[0];
    return h >= c->lo[0] && h <= c->hi[0];
}

/* inRange of one pixel (colour_mask() in tracker.py: a wrapping hue is [lo, 179] or [0, hi]). */
static inline int inside(const uint8_t *p, const colour_box_t *c)
{
    int b = p[0], g = p[1], r = p[2], v, vmin;
    if (!c->hsv)
        return b >= c->lo[0] && b <= c->hi[0] && g >= c->lo[1] && g <= c->hi[1] && r >= c->lo[2] && r <= c->hi[2];
    v = b > g ? b : g;
    v = v > r ? v : r;
    vmin = b < g ? b : g;
    vmin = vmin < r ? vmin : r;
    if (!sv_inside(v, v - vmin, c))
        return 0;
    return hue_inside(hue(b, g, r, v, v - vmin), c);
}

#define MAX_CROP 512 /* crop side; larger blobs are left to Python (WIN_ERROR) */

/* Squares of the support ellipse's normalised offsets, per column and per row: a pixel is
 * inside when dy2[y] + dx2[x] <= 1 (the same doubles as tracker.py's _support_masks). */
static void support_axis(double *out, int n, double c, double a)
{
    int i;
    for (i = 0; i < n; i++) {
        double d = ((double)i - c) / a;
        out[i] = d * d;
    }
}

static inline uint8_t saturate_u8(float v)
{
    long iv = lrintf(v);
    return (uint8_t)(iv < 0 ? 0 : (iv > 255 ? 255 : iv));
}

/* cv2.transform's 8-bit result for one pixel, in its two roundings (see the top of the file).
 * The fused one is exactly rounded however it is computed: as the CPU's instruction where the
 * CPU has it (x86 without FMA would fault on it), else through libm's fmaf, a call each. */
#define FRACTION_FUSED_BODY \
    return saturate_u8(fmaf(k[2], (float)px[2], fmaf(k[0], (float)px[0], k[1] * (float)px[1])) + k[3]);
#if defined(__GNUC__) && (defined(__x86_64__) || defined(__i386__))
__attribute__((target("fma"))) static uint8_t fraction_fused_fma(const float *k, const uint8_t *px) { FRACTION_FUSED_BODY }
static int cpu_has_fma(void) { return __builtin_cpu_supports("fma"); }
#else
static uint8_t fraction_fused_fma(const float *k, const uint8_t *px) { FRACTION_FUSED_BODY }
static int cpu_has_fma(void) { return 1; } /* fmaf is an instruction on the other targets we build for */
#endif
static uint8_t fraction_fused_libm(const float *k, const uint8_t *px) { FRACTION_FUSED_BODY }

static inline uint8_t fraction_plain(const float *k, const uint8_t *px)
{
    return saturate_u8(k[0] * (float)px[0] + k[1] * (float)px[1] + k[2] * (float)px[2] + k[3]);
}

typedef uint8_t (*fraction_fn)(const float *k, const uint8_t *px);

static fraction_fn fraction_for(int32_t fused)
{
    return !fused ? fraction_plain : (cpu_has_fma() ? fraction_fused_fma : fraction_fused_libm);
}

void window_transform(const uint8_t *bgr, int64_t n, const float *k, int32_t fma, uint8_t *out)
{
    fraction_fn fraction = fraction_for(fma);
    int64_t i;
    for (i = 0; i < n; i++)
        out[i] = fraction(k, bgr + 3 * i);
}

/* The blob's box + a 4 px ring (clipped to the patch box): colours, projection, moments. */
static void soft_observation(const uint8_t *img, int64_t stride, window_patch_t *p, const uint8_t *mask, int mw,
                             int mh, int fma)
{
    int cx0 = p->bx - 4 < 0 ? 0 : p->bx - 4, cy0 = p->by - 4 < 0 ? 0 : p->by - 4;
    int cx1 = p->bx + p->bw + 4 > mw ? mw : p->bx + p->bw + 4, cy1 = p->by + p->bh + 4 > mh ? mh : p->by + p->bh + 4;
    int cw = cx1 - cx0, ch = cy1 - cy0, x, y;
    double dx2[MAX_CROP], dy2[MAX_CROP];
    int64_t m00 = 0, m10 = 0, m01 = 0;
    float k[4];
    fraction_fn fraction;
    if (cw > MAX_CROP || ch > MAX_CROP) {
        p->status = WIN_ERROR;
        return;
    }
    /* the support ellipse: the blob's box grown by 2 px on each side */
    support_axis(dx2, cw, (p->bx - cx0) + (p->bw - 1) * 0.5, (p->bw + 4.0) * 0.5);
    support_axis(dy2, ch, (p->by - cy0) + (p->bh - 1) * 0.5, (p->bh + 4.0) * 0.5);
    if (p->measure_colour) {
        int64_t ring_sum[3] = {0, 0, 0}, blob_sum[3] = {0, 0, 0}, ring_n = 0, blob_n = 0;
        double bm[3], pm[3], d0, d1, d2, dd, s;
        for (y = 0; y < ch; y++) {
            const uint8_t *px = img + (int64_t)(p->y0 + cy0 + y) * stride + 3 * (int64_t)(p->x0 + cx0);
            const uint8_t *mrow = mask + (int64_t)(cy0 + y) * mw + cx0;
            for (x = 0; x < cw; x++, px += 3) {
                if (dy2[y] + dx2[x] > 1.0) {
                    ring_sum[0] += px[0], ring_sum[1] += px[1], ring_sum[2] += px[2], ring_n++;
                }
                if (mrow[x]) {
                    blob_sum[0] += px[0], blob_sum[1] += px[1], blob_sum[2] += px[2], blob_n++;
                }
            }
        }
        for (x = 0; x < 3; x++) { /* cv2.mean: the sum times (1 / count) */
            bm[x] = ring_n ? (double)ring_sum[x] * (1. / (double)ring_n) : 0.0;
            pm[x] = blob_n ? (double)blob_sum[x] * (1. / (double)blob_n) : 0.0;
        }
        d0 = pm[0] - bm[0], d1 = pm[1] - bm[1], d2 = pm[2] - bm[2];
        dd = d0 * d0 + d1 * d1 + d2 * d2;
        if (dd < 100.0 || (bm[0] == 0.0 && bm[1] == 0.0 && bm[2] == 0.0)) {
            p->status = WIN_NO_CONTRAST;
            return;
        }
        /* 255 * (I - background) . d / |d|^2: the 8-bit result saturates to the fraction's [0, 1] */
        s = 255.0 / dd;
        p->k[0] = (float)(d0 * s), p->k[1] = (float)(d1 * s), p->k[2] = (float)(d2 * s);
        p->k[3] = (float)(-(bm[0] * d0 + bm[1] * d1 + bm[2] * d2) * s);
        p->patch_bgr[0] = pm[0], p->patch_bgr[1] = pm[1], p->patch_bgr[2] = pm[2];
    }
    k[0] = p->k[0], k[1] = p->k[1], k[2] = p->k[2], k[3] = p->k[3];
    fraction = fraction_for(fma);
    for (y = 0; y < ch; y++) {
        const uint8_t *px = img + (int64_t)(p->y0 + cy0 + y) * stride + 3 * (int64_t)(p->x0 + cx0);
        int64_t row_sum = 0, row_x = 0;
        for (x = 0; x < cw; x++, px += 3) {
            int f;
            if (dy2[y] + dx2[x] > 1.0)
                continue;
            f = fraction(k, px);
            row_sum += f;
            row_x += (int64_t)x * f;
        }
        m00 += row_sum;
        m10 += row_x;
        m01 += (int64_t)y * row_sum;
    }
    if (m00 <= 0) {
        p->status = WIN_NO_WEIGHT;
        return;
    }
    p->u_px = (double)(p->x0 + cx0) + (double)m10 / (double)m00;
    p->v_px = (double)(p->y0 + cy0) + (double)m01 / (double)m00;
    p->area_px = (double)m00 / 255.0;
    p->status = WIN_MEASURED;
}

/* The colour look-up of one tracker: per 8x8x8 cell of BGR space (index b>>3, g>>3, r>>3) and
 * colour box i, two bits at 2i: 0 not classified yet, 1 no colour of the cell inside, 2 all of
 * them inside, 3 some (the exact test decides per pixel). Cells are classified on first sight by
 * testing all 512 of their colours, so the answer is exact and most pixels (the floor, far from
 * every box) cost one look-up instead of an HSV conversion. */
#define LUT_OUT 1
#define LUT_IN 2
#define LUT_MIXED 3
#define LUT_MAX_COLOURS 4

static inline int cell_of(int b, int g, int r)
{
    return (b >> 3) << 10 | (g >> 3) << 5 | (r >> 3);
}

static uint8_t classify_cell(int cell, const colour_box_t *colours, int n)
{
    int b0 = (cell >> 10) << 3, g0 = ((cell >> 5) & 31) << 3, r0 = (cell & 31) << 3;
    int count[LUT_MAX_COLOURS] = {0, 0, 0, 0}, i, b, g, r;
    uint8_t px[3], code = 0;
    for (b = b0; b < b0 + 8; b++)
        for (g = g0; g < g0 + 8; g++)
            for (r = r0; r < r0 + 8; r++) {
                px[0] = (uint8_t)b, px[1] = (uint8_t)g, px[2] = (uint8_t)r;
                for (i = 0; i < n; i++)
                    count[i] += inside(px, &colours[i]);
            }
    for (i = 0; i < n; i++)
        code |= (uint8_t)((count[i] == 0 ? LUT_OUT : count[i] == 512 ? LUT_IN : LUT_MIXED) << (2 * i));
    return code;
}

static inline uint8_t cell_code(const uint8_t *px, const colour_box_t *colours, int n, uint8_t *lut)
{
    int cell = cell_of(px[0], px[1], px[2]);
    uint8_t code = lut[cell];
    if (!code)
        code = lut[cell] = classify_cell(cell, colours, n);
    return code;
}

/* Whether a pixel is inside colour box i, through the look-up. */
static inline int lut_inside(const uint8_t *px, const colour_box_t *colours, int n, int i, uint8_t *lut)
{
    int state = (cell_code(px, colours, n, lut) >> (2 * i)) & 3;
    return state == LUT_IN || (state == LUT_MIXED && inside(px, &colours[i]));
}

/* _ramp_confidence(): 1 inside [g0, g1], falling linearly to 0 at l0 and l1. */
static double ramp(double x, double g0, double g1, double l0, double l1)
{
    double q;
    if (g0 <= x && x <= g1)
        return 1.0;
    if (x < g0)
        q = (x - l0) / (g0 - l0);
    else
        q = (l1 - x) / (l1 - g1);
    return q < 0.0 ? 0.0 : (q > 1.0 ? 1.0 : q);
}

/* _shape_quality(): a disc is round and fills pi/4 of its box. */
static double shape_quality(int w, int h, double count)
{
    double q, q2, fill;
    if (w <= 0 || h <= 0)
        return 0.0;
    q = ramp((double)(w < h ? w : h) / (double)(w > h ? w : h), 0.6, 1.0, 0.3, 1.0);
    if (w * h >= 16) {
        fill = count / (double)(w * h);
        q2 = ramp(fill < 1.0 ? fill : 1.0, 0.6, 1.0, 0.4, 1.0);
        q = q2 < q ? q2 : q;
    }
    return q;
}

/* _patch_box(): a patch's own box inside the window, in window pixels; 0 when too small. */
static int patch_box(const int *win, const window_patch_t *p, double margin_px, int *box)
{
    double hb = (p->r_px > 0 ? p->r_px : 8.0) + margin_px + 4.0 + p->extra_px;
    int a = (int)(p->pred_u_px - hb) - win[0], b = (int)(p->pred_v_px - hb) - win[1];
    int c = (int)(p->pred_u_px + hb) + 2 - win[0], d = (int)(p->pred_v_px + hb) + 2 - win[1];
    box[0] = a > 0 ? a : 0;
    box[1] = b > 0 ? b : 0;
    box[2] = c < win[2] - win[0] ? c : win[2] - win[0];
    box[3] = d < win[3] - win[1] ? d : win[3] - win[1];
    return box[2] - box[0] >= 3 && box[3] - box[1] >= 3;
}

/* ScaleMap.m_per_px() at (u, v) in search-region pixels; 0 when unknown. */
static double m_per_px(const track_ctx_t *ctx, double u, double v)
{
    int i, j;
    if (!ctx->grid)
        return 0.0;
    i = (int)((v + ctx->oy_px) / ctx->grid_step_px + 0.5);
    j = (int)((u + ctx->ox_px) / ctx->grid_step_px + 0.5);
    i = i > 0 ? i : 0;
    j = j > 0 ? j : 0;
    i = i < ctx->grid_rows - 1 ? i : ctx->grid_rows - 1;
    j = j < ctx->grid_cols - 1 ? j : ctx->grid_cols - 1;
    return ctx->grid[i * ctx->grid_cols + j];
}

/* _colour_match(): chroma (channel shares) and brightness against the learned colour. */
static double colour_match(const double *bgr, const double *learned, const track_ctx_t *ctx)
{
    double s = bgr[0] + bgr[1] + bgr[2], sl = learned[0] + learned[1] + learned[2], chroma, c, q, b, lim;
    if (s <= 1.0 || sl <= 1.0)
        return 0.0;
    chroma = fabs(bgr[0] / s - learned[0] / sl);
    c = fabs(bgr[1] / s - learned[1] / sl);
    chroma = c > chroma ? c : chroma;
    c = fabs(bgr[2] / s - learned[2] / sl);
    chroma = c > chroma ? c : chroma;
    lim = ctx->chroma_limit;
    if (chroma <= 0.5 * lim) {
        q = 1.0;
    } else {
        q = 1.0 - (chroma - 0.5 * lim) / (0.5 * lim);
        q = 0.0 > q ? 0.0 : q;
    }
    b = s / sl;
    if (!(ctx->brightness_lo <= b && b <= ctx->brightness_hi))
        return 0.0;
    return q;
}

/* _model_match(): how well a measured patch matches what was learned of it (1: nothing learned). */
static double model_match(const track_ctx_t *ctx, int i, const window_patch_t *p)
{
    double ratio, lo = ctx->learned_area_lo, hi = ctx->learned_area_hi, q;
    if (!ctx->models_known || !ctx->has_model[i])
        return 1.0;
    if (ctx->model_area_ratio[i] > 0)
        ratio = (p->exp_area_px > 0 ? p->area_px / p->exp_area_px : p->area_px) / ctx->model_area_ratio[i];
    else
        ratio = 1.0;
    q = ramp(ratio, lo + 0.5 * (1 - lo), 1 + 0.5 * (hi - 1), lo, hi);
    if (p->measure_colour && q > 0.0) {
        double c = colour_match(p->patch_bgr, ctx->model_bgr[i], ctx);
        q = c < q ? c : q;
    }
    return q;
}

/* _result(): confidence from the patches', the spacing and the jump from the prediction. */
static void result(track_ctx_t *ctx, const window_patch_t *patches, int first, int count, int code)
{
    const window_patch_t *a = &patches[first];
    double conf = 1.0, pu, pv;
    int i;
    for (i = first; i < first + count; i++)
        conf = patches[i].confidence < conf ? patches[i].confidence : conf;
    if (count == 2) {
        const window_patch_t *b = &patches[1];
        double mpp, sp_exp = 0.0;
        ctx->centre_u_px = 0.5 * (a->u_px + b->u_px);
        ctx->centre_v_px = 0.5 * (a->v_px + b->v_px);
        mpp = ctx->two ? m_per_px(ctx, ctx->centre_u_px, ctx->centre_v_px) : 0.0;
        if (mpp > 0)
            sp_exp = ctx->spacing_m / mpp;
        if (!(sp_exp != 0.0))
            sp_exp = ctx->spacing_px;
        if (sp_exp != 0.0) {
            double t = ctx->spacing_tolerance, lim = ctx->spacing_limit;
            double r = ramp(hypot(a->u_px - b->u_px, a->v_px - b->v_px) / sp_exp, 1 - t, 1 + t, 1 - lim, 1 + lim);
            conf = r < conf ? r : conf;
        }
        pu = (patches[0].pred_u_px + patches[1].pred_u_px) / 2;
        pv = (patches[0].pred_v_px + patches[1].pred_v_px) / 2;
    } else {
        ctx->centre_u_px = a->u_px;
        ctx->centre_v_px = a->v_px;
        pu = a->pred_u_px / 1;
        pv = a->pred_v_px / 1;
    }
    if (hypot(ctx->centre_u_px - pu, ctx->centre_v_px - pv) > ctx->max_jump_px)
        conf = ctx->tentative_confidence < conf ? ctx->tentative_confidence : conf;
    ctx->confidence = conf;
    ctx->result = code;
}

int32_t window_track(const uint8_t *img, int32_t width, int32_t height, int64_t stride, track_ctx_t *ctx,
                     int32_t n, double margin_px)
{
    const colour_box_t *colours = ctx->colours;
    int32_t ncolours = ctx->ncolours, mask_cap = ctx->mask_cap, *win = ctx->window;
    uint8_t *lut = ctx->lut, *masks = ctx->masks;
    window_patch_t *patches = ctx->patches;
    int32_t i, measured = 0, python = 0;
    double rmax, half;
    int x0 = 0, y0 = 0, x1 = 0, y1 = 0;
    ctx->result = RES_NONE;
    /* beyond int (or NaN), Python's int() raises: leave those to Python */
    if (n < 1 || n > 2 || (n == 2 && !ctx->two) || ncolours > LUT_MAX_COLOURS || !(fabs(margin_px) <= 1e8))
        return -2;
    for (i = 0; i < n; i++)
        if (!(fabs(patches[i].pred_u_px) <= 1e8) || !(fabs(patches[i].pred_v_px) <= 1e8) ||
            !(fabs(patches[i].extra_px) <= 1e8) || patches[i].colour < 0 || patches[i].colour >= ncolours)
            return -2;
    /* sizes from the scale map; without one, from the learned area (nothing is "expected") */
    rmax = 0.0;
    for (i = 0; i < n; i++) {
        window_patch_t *p = &patches[i];
        double mpp = m_per_px(ctx, p->pred_u_px, p->pred_v_px);
        p->r_px = mpp > 0 && ctx->radius_m[i] > 0 ? ctx->radius_m[i] / mpp : 0.0;
        p->exp_area_px = p->r_px > 0 ? WIN_PI * p->r_px * p->r_px : 0.0;
        rmax = i == 0 || p->r_px > rmax ? p->r_px : rmax;
    }
    if (rmax <= 0 && ctx->models_known)
        for (i = 0; i < n; i++)
            patches[i].r_px = ctx->has_model[i] && ctx->model_area_ratio[i] > 0
                                  ? sqrt(ctx->model_area_ratio[i] / WIN_PI) : 0.0;
    for (i = 0; i < n; i++)
        if (!(fabs(patches[i].r_px) <= 1e8))
            return -2;
    /* the window around both predictions (as _measure_window) */
    rmax = patches[0].r_px;
    if (n == 2 && patches[1].r_px > rmax)
        rmax = patches[1].r_px;
    half = rmax > 0 ? rmax + margin_px + 4.0 : 12.0 + margin_px;
    for (i = 0; i < n; i++) { /* each patch's box, grown by its extra (a hidden disc) */
        const window_patch_t *p = &patches[i];
        double e = n == 2 ? p->extra_px : 0.0;
        int a = (int)(p->pred_u_px - half - e), b = (int)(p->pred_v_px - half - e);
        int c = (int)(p->pred_u_px + half + e), d = (int)(p->pred_v_px + half + e);
        if (i == 0 || a < x0) x0 = a;
        if (i == 0 || b < y0) y0 = b;
        if (i == 0 || c > x1) x1 = c;
        if (i == 0 || d > y1) y1 = d;
    }
    x1 += 2, y1 += 2;
    x0 = x0 > 0 ? x0 : 0, y0 = y0 > 0 ? y0 : 0;
    x1 = x1 < width ? x1 : width, y1 = y1 < height ? y1 : height;
    if (x1 - x0 < 3 || y1 - y0 < 3)
        return -1;
    /* (the Python path widens narrow windows to 64 columns for OpenCV's SIMD HSV; a patch box
     * lies inside the window or is clipped by the image either way, so nothing changes here) */
    win[0] = x0, win[1] = y0, win[2] = x1, win[3] = y1;
    for (i = 0; i < n; i++) {
        window_patch_t *p = &patches[i];
        uint8_t *mask = masks + (int64_t)i * mask_cap;
        int box[4], w, h, x, y, ci = p->colour;
        int xmin, xmax = -1, ymin, ymax = -1;
        if (!patch_box(win, p, margin_px, box)) {
            p->status = WIN_EMPTY; /* too small a box: nothing measured (as _patch_box's None) */
            p->x0 = p->y0 = p->x1 = p->y1 = 0;
            continue;
        }
        p->x0 = x0 + box[0], p->y0 = y0 + box[1], p->x1 = x0 + box[2], p->y1 = y0 + box[3];
        w = p->x1 - p->x0, h = p->y1 - p->y0;
        xmin = w, ymin = h;
        if (w * h > mask_cap) {
            p->status = WIN_ERROR;
            python = 1;
            continue;
        }
        for (y = 0; y < h; y++) {
            const uint8_t *row = img + (int64_t)(p->y0 + y) * stride + 3 * (int64_t)p->x0;
            uint8_t *mrow = mask + (int64_t)y * w;
            int row_min = w, row_max = -1;
            for (x = 0; x < w; x++) {
                int in = lut_inside(row + 3 * x, colours, ncolours, ci, lut);
                mrow[x] = in ? 255 : 0;
                if (in) {
                    if (row_min == w) row_min = x;
                    row_max = x;
                }
            }
            if (row_max >= 0) {
                if (row_min < xmin) xmin = row_min;
                if (row_max > xmax) xmax = row_max;
                if (ymin == h) ymin = y;
                ymax = y;
            }
        }
        if (xmax < 0) {
            p->status = WIN_EMPTY;
            continue;
        }
        p->bx = xmin, p->by = ymin, p->bw = xmax - xmin + 1, p->bh = ymax - ymin + 1;
        {
            /* the common case (as _patch_from_mask): one disc-sized blob in the box */
            double r = p->r_px, box_area = 0.785 * p->bw * p->bh, size = WIN_PI * r * r;
            int big = p->bw > p->bh ? p->bw : p->bh;
            if (!(r > 0 && p->area_lo <= box_area / size && box_area / size <= p->area_hi && big <= 2.0 * r + 4.0)) {
                p->status = WIN_GENERAL;
                python = 1;
                continue;
            }
        }
        soft_observation(img, stride, p, mask, w, h, ctx->transform_fma);
        if (p->status == WIN_ERROR)
            python = 1;
        if (p->status != WIN_MEASURED)
            continue;
        {
            /* _observation() and the geometric part of _patch_confidence() */
            int bx = p->x0 + p->bx, by = p->y0 + p->by;
            double q = shape_quality(p->bw, p->bh, p->area_px), conf;
            if (bx <= 0 || by <= 0 || bx + p->bw >= width || by + p->bh >= height)
                q = 0.3 < q ? 0.3 : q; /* cut by the image border: the centroid is pulled inward */
            p->quality = q;
            conf = q;
            if (p->exp_area_px > 0) {
                double a = ramp(p->area_px / p->exp_area_px, p->area_lo, p->area_hi, p->limit_lo, p->limit_hi);
                conf = a < conf ? a : conf;
            }
            {
                double m = model_match(ctx, i, p);
                conf = m < conf ? m : conf;
            }
            p->confidence = conf;
        }
        measured++;
    }
    if (python) {
        ctx->result = RES_PYTHON;
        return measured;
    }
    /* _measure_window's choice: both discs, one of them, or nothing */
    if (n == 1) {
        if (patches[0].status == WIN_MEASURED)
            result(ctx, patches, 0, 1, RES_TWO);
    } else {
        int have0 = patches[0].status == WIN_MEASURED, have1 = patches[1].status == WIN_MEASURED;
        int good0 = have0 && patches[0].confidence >= ctx->accept_confidence;
        int good1 = have1 && patches[1].confidence >= ctx->accept_confidence;
        if (good0 && good1)
            result(ctx, patches, 0, 2, RES_TWO);
        else if (good0 != good1)
            result(ctx, patches, good0 ? 0 : 1, 1, good0 ? RES_FRONT : RES_REAR);
        else if (have0 && have1)
            result(ctx, patches, 0, 2, RES_TWO);
    }
    return measured;
}

int64_t subsample_masks(const uint8_t *img, int64_t stride, int32_t x0, int32_t y0, int32_t sw, int32_t sh,
                        int32_t dw, int32_t dh, const colour_box_t *colours, int32_t n, uint8_t *lut,
                        uint8_t *masks)
{
    /* as OpenCV's resizeNN: fx = dst / src, source index = min(cvFloor(i * (1 / fx)), src - 1) */
    double ifx = 1. / ((double)dw / sw), ify = 1. / ((double)dh / sh);
    int64_t plane = (int64_t)dw * dh, count = 0;
    int32_t x, y, i, xofs[4096];
    uint8_t all_out = 0;
    if (dw > 4096 || n > LUT_MAX_COLOURS || n < 1)
        return -1;
    for (i = 0; i < n; i++)
        all_out |= (uint8_t)(LUT_OUT << (2 * i));
    memset(masks, 0, (size_t)(n * plane));
    for (x = 0; x < dw; x++) {
        int sx = (int)floor(x * ifx);
        xofs[x] = 3 * (x0 + (sx < sw - 1 ? sx : sw - 1));
    }
    for (y = 0; y < dh; y++) {
        int sy = (int)floor(y * ify);
        const uint8_t *row = img + (int64_t)(y0 + (sy < sh - 1 ? sy : sh - 1)) * stride;
        uint8_t *mrow = masks + (int64_t)y * dw;
        for (x = 0; x < dw; x++) {
            const uint8_t *px = row + xofs[x];
            uint8_t code = cell_code(px, colours, n, lut);
            int any = 0;
            if (code == all_out) /* the common case: the masks are cleared already */
                continue;
            for (i = 0; i < n; i++) {
                int state = (code >> (2 * i)) & 3;
                int in = state == LUT_IN || (state == LUT_MIXED && inside(px, &colours[i]));
                if (in)
                    mrow[i * plane + x] = 255;
                any |= in;
            }
            count += any;
        }
    }
    return count;
}

/* -- the acquisition's blobs: what cv2.findContours(RETR_EXTERNAL) + boundingRect + countNonZero
 * give on a mask, when that is simple. 8-connected components by one raster pass with union-find
 * (each label carries its bounding box; the smaller label, the earlier first pixel, stays the
 * root), in findContours' order (the last first pixel first). A component inside a hole of
 * another is not an external contour: that needs its box strictly inside the other's, and then
 * (or beyond MASK_MAX_LABELS labels) the caller asks OpenCV instead. */
#define MASK_MAX_LABELS 1024
#define MASK_MAX_WIDTH 4096

typedef struct {
    int32_t parent, x0, y0, x1, y1;
} mlabel_t;

static int32_t mfind(mlabel_t *lab, int32_t a)
{
    while (lab[a].parent != a) {
        lab[a].parent = lab[lab[a].parent].parent;
        a = lab[a].parent;
    }
    return a;
}

static void munion(mlabel_t *lab, int32_t a, int32_t b)
{
    a = mfind(lab, a), b = mfind(lab, b);
    if (a == b)
        return;
    if (b < a) {
        int32_t t = a;
        a = b, b = t;
    }
    lab[b].parent = a;
    if (lab[b].x0 < lab[a].x0) lab[a].x0 = lab[b].x0;
    if (lab[b].y0 < lab[a].y0) lab[a].y0 = lab[b].y0;
    if (lab[b].x1 > lab[a].x1) lab[a].x1 = lab[b].x1;
    if (lab[b].y1 > lab[a].y1) lab[a].y1 = lab[b].y1;
}

/* Blobs of a w x h 0/255 mask as (x, y, w, h, count) rows in `out` (at most max_out, boxes of one
 * pixel left out as _blobs() does); returns their number, or -1: ask OpenCV. */
int32_t mask_blobs(const uint8_t *m, int32_t w, int32_t h, int32_t *out, int32_t max_out)
{
    static __thread mlabel_t lab[MASK_MAX_LABELS + 1];
    static __thread int32_t rows[2][MASK_MAX_WIDTH + 2];
    int32_t nlab = 0, x, y, i, j, nroot = 0, roots[MASK_MAX_LABELS], nout = 0;
    int32_t *prev = rows[0], *cur = rows[1];
    if (w > MASK_MAX_WIDTH || w < 1 || h < 1)
        return -1;
    memset(prev, 0, sizeof(int32_t) * (size_t)(w + 2));
    for (y = 0; y < h; y++) {
        const uint8_t *mrow = m + (int64_t)y * w;
        int32_t *t;
        for (x = 0; x < w; x++) {
            int32_t l = 0, c;
            if (!mrow[x]) {
                cur[x + 1] = 0;
                continue;
            }
            /* neighbours already seen: W, NW, N, NE (row buffers are offset by one) */
            if ((c = cur[x])) l = c;
            if ((c = prev[x])) { if (l) munion(lab, l, c); else l = c; }
            if ((c = prev[x + 1])) { if (l) munion(lab, l, c); else l = c; }
            if ((c = prev[x + 2])) { if (l) munion(lab, l, c); else l = c; }
            if (!l) {
                if (nlab >= MASK_MAX_LABELS)
                    return -1;
                l = ++nlab;
                lab[l].parent = l, lab[l].x0 = lab[l].x1 = x, lab[l].y0 = lab[l].y1 = y;
            } else {
                int32_t r = mfind(lab, l);
                if (x < lab[r].x0) lab[r].x0 = x;
                if (x > lab[r].x1) lab[r].x1 = x;
                if (y > lab[r].y1) lab[r].y1 = y;
            }
            cur[x + 1] = l;
        }
        cur[0] = 0, cur[w + 1] = 0;
        t = prev, prev = cur, cur = t;
    }
    for (i = 1; i <= nlab; i++)
        if (lab[i].parent == i)
            roots[nroot++] = i;
    for (i = 0; i < nroot; i++) /* a box strictly inside another: maybe in its hole */
        for (j = 0; j < nroot; j++) {
            const mlabel_t *a = &lab[roots[i]], *b = &lab[roots[j]];
            if (i != j && b->x0 < a->x0 && b->y0 < a->y0 && b->x1 > a->x1 && b->y1 > a->y1)
                return -1;
        }
    for (i = nroot - 1; i >= 0; i--) { /* findContours' order: the last first pixel first */
        const mlabel_t *a = &lab[roots[i]];
        int32_t bw = a->x1 - a->x0 + 1, bh = a->y1 - a->y0 + 1, count = 0;
        if (bw * bh < 2)
            continue;
        if (nout >= max_out)
            return -1;
        for (y = a->y0; y <= a->y1; y++) {
            const uint8_t *mrow = m + (int64_t)y * w;
            for (x = a->x0; x <= a->x1; x++)
                count += mrow[x] != 0;
        }
        out[5 * nout] = a->x0, out[5 * nout + 1] = a->y0, out[5 * nout + 2] = bw, out[5 * nout + 3] = bh;
        out[5 * nout + 4] = count;
        nout++;
    }
    return nout;
}
