/* paint.h -- see paint.c. Float32 throughout, as the numpy renderer it replaces. */
#ifndef PAINT_H
#define PAINT_H

/* The ROI being painted and the frame-wide arrays it reads. */
typedef struct {
    int h, w;          /* ROI size [px]; img is h*w*3 floats (BGR), row-major */
    int u0, v0;        /* ROI origin in the frame [px] */
    int frame_w;       /* frame width [px]: the row stride of plane_x, plane_y, gain */
    const float *plane_x, *plane_y; /* floor-frame point [m] of every pixel on the painted plane */
    const float *gain; /* lighting gain of every pixel */
    float inv_foot;    /* 1 / pixel footprint [1/m] */
} paint_view_t;

typedef struct {
    float mid_x, mid_y;                 /* plate centre [m] */
    float cos_t, sin_t, minus_sin_t;    /* its heading */
    float half_length, half_width;      /* [m] */
    float bgr[3];                       /* colour, 0..255 */
} paint_plate_t;

typedef struct {
    int bu0, bv0, bu1, bv1; /* the box around the disc's path, ROI pixels, [bu0, bu1) x [bv0, bv1) */
    float radius;           /* [m] */
    float bgr[3];
} paint_disc_t;

void paint_plate(const paint_view_t *v, float *img, const paint_plate_t *p);
/* the disc at n_poses sub-exposure centres (floor frame [m]), coverage averaged */
void paint_disc(const paint_view_t *v, float *img, const paint_disc_t *d, const float *centres_x,
                const float *centres_y, int n_poses);
#endif
