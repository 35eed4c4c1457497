# A head band: four 14 mm markers on short posts around an elastic band at the forehead, spread around the head
# so that any three of them span a wide triangle (the band is posed well with one hidden).
# Target frame: origin at the centre of the band's circle, x to the wearer's right, y forward (the nose),
# z up; worn level, the pose's heading, pitch and roll are the head's. Marker positions in mm.
# All six inter-marker distances differ by at least 15 mm (121.0, 143.0, 158.8, 175.4, 198.3, 217.5 mm), so the
# band is found and oriented without ambiguity.
name: head_band
description: head band, markers around the head (head orientation as a 6-DOF signal)
units: mm
markers_mm:
  - [0.0, 99.0, -5.0]       # centre of the forehead
  - [-105.0, 39.0, -1.0]    # left temple
  - [104.0, -21.0, -3.0]    # right side, above the ear
  - [-52.0, -86.0, 44.0]    # back left, on a tall post
