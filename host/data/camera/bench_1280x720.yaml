# ROS camera_info (camera_calibration_parsers format).
# The bench webcam in its 1280x720 (16:9) mode: same lens, the sensor cropped top and
# bottom, used by 'host bench vision' for the 1280x720 figures.
image_width: 1280
image_height: 720
camera_name: bench_webcam_720p
camera_matrix: {rows: 3, cols: 3, data: [916.0, 0.0, 644.8, 0.0, 917.2, 354.2, 0.0, 0.0, 1.0]}
distortion_model: plumb_bob
distortion_coefficients: {rows: 1, cols: 5, data: [-0.085, 0.021, 0.0006, -0.0004, 0.0]}
rectification_matrix: {rows: 3, cols: 3, data: [1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0]}
projection_matrix: {rows: 3, cols: 4, data: [916.0, 0.0, 644.8, 0.0, 0.0, 917.2, 354.2, 0.0, 0.0, 0.0, 1.0, 0.0]}
