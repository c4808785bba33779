# a recording of a run's camera frames (host/recording.py; replay: host replay)
format: tde-robot-recording
version: 1
video: video.mkv
codec: FFV1
robot: robot
source: sim
loop_t0_s: 0.010000000000000002
frames: 12
complete: true
width_px: 640
height_px: 480
frames_left_out: 0
