# The treadmill's frame: a marker on each handrail end and one on top of the console.
# Target frame: origin at the centre of the belt's surface, y the walking direction (towards the console),
# x to the walker's right, z up. Marker positions in mm (a belt about 0.9 m wide, handrails about 0.93 m up).
# All ten inter-marker distances differ by at least 57 mm (546.5 ... 1343.5 mm); five markers so that the frame
# is still found with two of them hidden by the walker's arms.
name: treadmill_frame
description: treadmill frame, origin at the belt's centre, y the walking direction
units: mm
markers_mm:
  - [-433.0, 248.0, 914.0]    # left handrail, front
  - [430.0, 296.0, 942.0]     # right handrail, front
  - [-427.0, -537.0, 925.0]   # left handrail, back
  - [449.0, -250.0, 957.0]    # right handrail, back
  - [12.0, 677.0, 1297.0]     # top of the console
