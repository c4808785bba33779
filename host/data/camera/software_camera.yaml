# Software camera of the sim bench scenario (sim/camera.py). Paths are relative to this file.
format: software_camera
version: 1
camera: bench_640x480.yaml
floor: bench_floor.yaml
markers: ../markers/bench_robot.yaml
fps: 30.0
latency_s: 0.060          # capture -> readable (typical USB webcam: 30..100 ms)
exposure_s: 0.010         # motion blur
noise_sigma_dn: 2.5       # sensor noise, 8-bit DN
blur_sigma_px: 0.6        # lens + demosaicing
jpeg_quality: 80          # MJPEG webcam stream; 0 = uncompressed
drop_probability: 0.01
table_size_m: [2.0, 1.5]
table_bgr: [95, 130, 165]  # light wood
floor_bgr: [70, 70, 75]
lighting: {min_gain: 0.7, direction_rad: 0.6, shadow_gain: 0.75, shadow_x_m: -0.45, shadow_width_m: 0.18, shadow_edge_m: 0.05}
distractors:
  # objects of the marker colours on the table: a green mug, a blue notebook, a green
  # bottle cap of the patch size, a blue pen
  - {shape: disc, x_m: 0.62, y_m: 0.42, size_m: [0.045], bgr: [45, 160, 55]}
  - {shape: rect, x_m: -0.65, y_m: -0.45, size_m: [0.21, 0.15], bgr: [190, 95, 35], angle_rad: 0.3}
  - {shape: disc, x_m: -0.55, y_m: 0.5, size_m: [0.017], bgr: [40, 165, 50]}
  - {shape: rect, x_m: 0.5, y_m: -0.5, size_m: [0.14, 0.012], bgr: [200, 100, 30], angle_rad: -0.8}
  # An occluder above the robots (height_m > marker height) hides the marker as it passes
  # below, e.g. a cable across the table (uncomment to exercise loss and re-acquisition):
  # - {shape: rect, x_m: 0.0, y_m: 0.0, size_m: [0.06, 2.0], bgr: [40, 40, 45], height_m: 0.3}
