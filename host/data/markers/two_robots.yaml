# Two robots, each with its own colour pair (green/blue and magenta/yellow).
format: markers
version: 1
robots:
  - name: robot
    height_m: 0.09
    reference_offset_m: 0.0
    plate: {length_m: 0.16, width_m: 0.11, bgr: [225, 225, 225]}
    front: {offset_m: 0.045, radius_m: 0.018, hsv_low: [45, 100, 50], hsv_high: [75, 255, 255], bgr: [40, 170, 50]}
    rear: {offset_m: -0.045, radius_m: 0.018, hsv_low: [98, 120, 50], hsv_high: [120, 255, 255], bgr: [200, 100, 30]}
  - name: robot2
    height_m: 0.09
    reference_offset_m: 0.0
    plate: {length_m: 0.16, width_m: 0.11, bgr: [225, 225, 225]}
    front: {offset_m: 0.045, radius_m: 0.018, hsv_low: [145, 110, 50], hsv_high: [165, 255, 255], bgr: [180, 60, 200]}
    rear: {offset_m: -0.045, radius_m: 0.018, hsv_low: [20, 120, 60], hsv_high: [32, 255, 255], bgr: [30, 200, 230]}
