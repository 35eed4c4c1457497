# A head band: four 14 mm markers on short posts around an elastic band at the forehead.
# Target frame: origin at the centre of the band's circle, x to the wearer's right, y forward (the nose),
# z up; worn level, the pose's heading, pitch and roll are the head's. Marker positions in mm.
# All six inter-marker distances differ by at least 29 mm (46.2, 76.0, 112.3, 142.4, 175.6, 204.8 mm), so the
# band is found and oriented without ambiguity; no three markers are in a line.
name: head_band
description: head band, markers around the forehead (head orientation as a 6-DOF signal)
units: mm
markers_mm:
  - [0.0, 107.0, 46.0]      # centre of the forehead, on the tallest post
  - [-68.0, 83.0, 22.0]     # above the left eyebrow
  - [101.0, -32.0, 10.0]    # right side, behind the ear
  - [43.0, 96.0, 33.0]      # right of the forehead centre
