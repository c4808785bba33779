# Floor pose, written by 'host calibrate floor' (docs/calibration.md)
format: floor_pose
version: 1
frame: 'floor: x right, y away from the camera''s bottom edge, z up; X_cam = R(rvec)
  X_floor + tvec'
rvec: [3.0891587182206255, 0.021566746680018976, 0.0005647451370654954]
tvec_m: [-0.020272168310925785, 0.019351724062652224, 1.5210570502015288]
camera_position_m: [0.02, -0.06, 1.52]
source: 'bench default: camera 1.52 m above the table centre, tilted 3 deg toward
  +y'
