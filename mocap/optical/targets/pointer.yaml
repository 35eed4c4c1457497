# A hand-held pointer: a rod with two markers on it and two on side arms near the grip.
# Target frame: origin at the pointer's tip, y along the rod towards the tip (where it points), x to the right
# and z up when held level with the left arm's marker up. Marker positions in mm.
# All six inter-marker distances differ by at least 12 mm (87.9, 102.4, 118.8, 130.9, 150.5, 182.0 mm).
name: pointer
description: hand-held pointer, tip at the origin, pointing along +y
units: mm
markers_mm:
  - [0.0, -65.0, 0.0]       # on the rod, near the tip
  - [0.0, -247.0, 0.0]      # on the rod, at the back end
  - [61.0, -146.0, 14.0]    # right arm
  - [-55.0, -197.0, 47.0]   # left arm, raised
