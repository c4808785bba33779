# Marker geometry and colour bounds (docs/calibration.md); HSV is OpenCV's (H 0..179)
format: markers
version: 1
robots:
- name: robot
  height_m: 0.09
  reference_offset_m: 0.0
  plate:
    length_m: 0.16
    width_m: 0.11
    bgr: [225, 225, 225]
  front:
    offset_m: 0.045
    radius_m: 0.018
    hsv_low: [45, 100, 50]
    hsv_high: [75, 255, 255]
    bgr: [40, 170, 50]
  rear:
    offset_m: -0.045
    radius_m: 0.018
    hsv_low: [98, 120, 50]
    hsv_high: [120, 255, 255]
    bgr: [200, 100, 30]
