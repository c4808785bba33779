# Marker of the default bench robot (~0.5 kg, ~0.15 m Makerfire-class Arduino robot):
# a light-grey card on the top deck, 0.09 m above the floor, with a green disc at the
# front and a blue disc at the rear (3.6 cm diameter, 9 cm apart). HSV is OpenCV's
# (H 0..179, S and V 0..255); learn your own bounds with 'host calibrate colour'.
# A second robot would get its own colour pair (e.g. magenta/yellow), see 'robot2' in
# two_robots.yaml.
format: markers
version: 1
robots:
  - name: robot
    height_m: 0.09
    reference_offset_m: 0.0
    plate: {length_m: 0.16, width_m: 0.11, bgr: [225, 225, 225]}
    front: {offset_m: 0.045, radius_m: 0.018, hsv_low: [45, 100, 50], hsv_high: [75, 255, 255], bgr: [40, 170, 50]}
    rear: {offset_m: -0.045, radius_m: 0.018, hsv_low: [98, 120, 50], hsv_high: [120, 255, 255], bgr: [200, 100, 30]}
