"""Builds the two compiled helpers (cffi, API mode): ``python -m sim.native.build``.

``make setup`` runs it. Without them everything still runs, in pure Python (a warning says so).

* ``sim.native._sim_native``: the plant's RK4 step (plant_step.c, the same arithmetic as
  sim/plant.py), the software camera's painting of a robot (paint.c, as sim/camera.py's numpy
  code, bit for bit) and the firmware model: the board's own state machine and frame decoder
  (firmware/lib/fwcore, firmware/lib/protocol) behind a simulated wire (fwsim.c).
* ``host.native._host_native``: the run log's CSV row formatter (host/native/rowfmt.c) and the
  tracker's window measurement
  (host/native/window.c: HSV, colour box, blob box, soft centroid in one call per window).
"""

from __future__ import annotations

import shutil
import sys
import tempfile
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]
SIM_NATIVE = ROOT / "sim" / "native"
HOST_NATIVE = ROOT / "host" / "native"
FIRMWARE_LIB = ROOT / "firmware" / "lib"

SIM_CDEF = """
typedef struct {
    double wheel_radius_m, half_track_m, com_offset_m, viscous, coulomb, inv_m, inv_j;
    int dc_motor;
    double torque_limit_nm;
    double pwm_levels, supply_v, driver_drop_v, k_e, gain, motor_wheel_radius_m, motor_half_track_m;
    int paper_disturbance;
    double dist_amplitude_n, dist_rate_rad_s;
} plant_params_t;
void plant_rk4_step(const plant_params_t *p, double *state, double t, double h, double duty_r, double duty_l,
                    double *tau_out);
int plant_advance(const plant_params_t *p, double *state, double *t_io, double t_to, double max_step_s,
                  double stable_step_s, double duty_r, double duty_l, double *tau_out, double *poses, int max_poses);

typedef struct { int16_t applied[2]; uint8_t state; ...; } fw_core_t;
typedef struct { fw_core_t core; uint32_t lost_bytes; ...; } fwsim_t;
void fwsim_init(fwsim_t *s, double now_s, double byte_s, uint32_t tx_ring_bytes, double boot_delay_s,
                uint8_t board, uint8_t driver, uint16_t battery_mv);
void fwsim_reset(fwsim_t *s, double t_s, uint8_t cause);
void fwsim_set_battery(fwsim_t *s, uint16_t mv);
void fwsim_advance(fwsim_t *s, double t_from, double t_to);
void fwsim_host_write(fwsim_t *s, double now_s, const uint8_t *data, uint32_t n);
uint32_t fwsim_host_available(const fwsim_t *s, double now_s);
uint32_t fwsim_host_read(fwsim_t *s, double now_s, uint8_t *out, uint32_t size);
void fwsim_clear_to_host(fwsim_t *s);
void fwsim_motor_duty(const fwsim_t *s, double *out);

typedef struct {
    int h, w, u0, v0, frame_w;
    const float *plane_x, *plane_y, *gain;
    float inv_foot;
} paint_view_t;
typedef struct {
    float mid_x, mid_y, cos_t, sin_t, minus_sin_t, half_length, half_width;
    float bgr[3];
} paint_plate_t;
typedef struct {
    int bu0, bv0, bu1, bv1;
    float radius;
    float bgr[3];
} paint_disc_t;
void paint_plate(const paint_view_t *v, float *img, const paint_plate_t *p);
void paint_disc(const paint_view_t *v, float *img, const paint_disc_t *d, const float *centres_x,
                const float *centres_y, int n_poses);
"""

HOST_CDEF = """
size_t rowfmt_csv(const double *values, size_t rows, size_t cols, char *out, size_t cap);
"""

# -- the tracker's window (host/native/window.c, host/vision/native_window.py) --
WINDOW_CDEF = """
typedef struct { uint8_t lo[3], hi[3]; uint8_t hsv; uint8_t wraps; uint8_t dlo[256], dhi[256]; } colour_box_t;
void colour_prepare(colour_box_t *c);
typedef struct {
    double pred_u_px, pred_v_px;
    double extra_px;
    double r_px;
    double exp_area_px;
    int32_t measure_colour;
    float k[4];
    int32_t colour;
    double area_lo, area_hi;
    double limit_lo, limit_hi;
    int32_t status;
    int32_t x0, y0, x1, y1;
    int32_t bx, by, bw, bh;
    double u_px, v_px, area_px;
    double quality;
    double confidence;
    double patch_bgr[3];
} window_patch_t;
typedef struct {
    const colour_box_t *colours;
    int32_t ncolours;
    uint8_t *lut;
    window_patch_t *patches;
    uint8_t *masks;
    int32_t mask_cap;
    int32_t window[4];
    const double *grid;
    int32_t grid_rows, grid_cols;
    double grid_step_px;
    double ox_px, oy_px;
    double radius_m[2];
    double spacing_m;
    int32_t two;
    int32_t transform_fma;
    double accept_confidence, tentative_confidence, max_jump_px;
    double spacing_tolerance, spacing_limit;
    double learned_area_lo, learned_area_hi, chroma_limit, brightness_lo, brightness_hi;
    int32_t models_known;
    int32_t has_model[2];
    double model_area_ratio[2];
    double model_bgr[2][3];
    double spacing_px;
    int32_t result;
    double confidence;
    double centre_u_px, centre_v_px;
} track_ctx_t;
int32_t window_track(const uint8_t *img, int32_t width, int32_t height, int64_t stride, track_ctx_t *ctx,
                     int32_t n, double margin_px);
int64_t subsample_masks(const uint8_t *img, int64_t stride, int32_t x0, int32_t y0, int32_t sw, int32_t sh,
                        int32_t dw, int32_t dh, const colour_box_t *colours, int32_t n, uint8_t *lut,
                        uint8_t *masks);
int32_t mask_blobs(const uint8_t *m, int32_t w, int32_t h, int32_t *out, int32_t max_out);
void window_transform(const uint8_t *bgr, int64_t n, const float *k, int32_t fma, uint8_t *out);
void window_bgr2hsv(const uint8_t *bgr, uint8_t *hsv, int64_t n);
"""
WINDOW_SOURCES = [HOST_NATIVE / "window.c"]

# no fused multiply-add: the plant step must round exactly like the Python one
CFLAGS = ["-O2", "-std=c99", "-ffp-contract=off", "-fno-fast-math", "-Wall"]


def _compile(name: str, cdef: str, header: str, sources: list[Path], include_dirs: list[Path], target_dir: Path,
             verbose: bool) -> Path:
    from cffi import FFI

    ffi = FFI()
    ffi.cdef(cdef)
    ffi.set_source(name, header, sources=[str(p) for p in sources], include_dirs=[str(p) for p in include_dirs],
                   extra_compile_args=CFLAGS, libraries=["m"])
    with tempfile.TemporaryDirectory() as tmp:  # objects and generated C stay out of the tree
        built = Path(ffi.compile(tmpdir=tmp, verbose=verbose))
        target = target_dir / built.name
        partial = target.with_name(target.name + ".part")
        shutil.copyfile(built, partial)
        partial.replace(target)  # atomic: a running sim never loads half a file
    return target


def build(verbose: bool = False) -> list[Path]:
    fw = [FIRMWARE_LIB / "fwcore", FIRMWARE_LIB / "protocol"]
    return [
        _compile("sim.native._sim_native", SIM_CDEF, '#include "plant_step.h"\n#include "fwsim.h"\n#include "paint.h"\n',
                 [SIM_NATIVE / "plant_step.c", SIM_NATIVE / "fwsim.c", SIM_NATIVE / "paint.c", fw[0] / "fwcore.c",
                  fw[1] / "protocol.c"],
                 [SIM_NATIVE, *fw], SIM_NATIVE, verbose),
        _compile("host.native._host_native", HOST_CDEF + WINDOW_CDEF, '#include "rowfmt.h"\n#include "window.h"\n',
                 [HOST_NATIVE / "rowfmt.c", *WINDOW_SOURCES],
                 [HOST_NATIVE], HOST_NATIVE, verbose),
    ]


if __name__ == "__main__":
    for path in build(verbose="-v" in sys.argv):
        print(f"built {path.relative_to(ROOT)}")
