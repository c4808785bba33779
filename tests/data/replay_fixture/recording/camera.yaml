# ROS camera_info (camera_calibration_parsers format), written by 'host calibrate intrinsics'
image_width: 640
image_height: 480
camera_name: bench_webcam
camera_matrix:
  rows: 3
  cols: 3
  data: [458.0, 0.0, 322.4, 0.0, 458.6, 237.1, 0.0, 0.0, 1.0]
distortion_model: plumb_bob
distortion_coefficients:
  rows: 1
  cols: 5
  data: [-0.085, 0.021, 0.0006, -0.0004, 0.0]
rectification_matrix:
  rows: 3
  cols: 3
  data: [1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0]
projection_matrix:
  rows: 3
  cols: 4
  data: [458.0, 0.0, 322.4, 0.0, 0.0, 458.6, 237.1, 0.0, 0.0, 0.0, 1.0, 0.0]
