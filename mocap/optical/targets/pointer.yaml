# A hand-held pointer: a rod with two markers on it and two on side arms near the grip.
# Target frame: origin at the pointer's tip, y along the rod towards the tip (where it points), x to the right
# and z up when held level with the arms' markers up. Marker positions in mm.
# All six inter-marker distances differ by at least 18 mm (54.9, 82.0, 100.8, 120.6, 143.9, 170.0 mm).
name: pointer
description: hand-held pointer, tip at the origin, pointing along +y
units: mm
markers_mm:
  - [0.0, -89.0, 0.0]       # on the rod, near the tip
  - [0.0, -259.0, 0.0]      # on the rod, at the back end
  - [43.0, -122.0, -9.0]    # right arm
  - [-47.0, -151.0, 26.0]   # left arm, raised
