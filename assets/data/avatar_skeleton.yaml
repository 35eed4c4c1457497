# The avatar's default skeleton (metres). A calibrated patient skeleton from mocap/ uses the same shape:
# each segment hangs from its parent's joint at `offset_m` (parent's rest frame: x right, y forward, z up)
# and points along `direction` for `length_m`. Local rotations from the `pose` signal apply at the joint.
schema: 1
segments:
  - {name: pelvis,      parent: null,        offset_m: [0, 0, 0.95],       direction: [0, 0, 1],  length_m: 0.14, radius_m: 0.15}
  - {name: torso,       parent: pelvis,      offset_m: [0, 0, 0.12],       direction: [0, 0, 1],  length_m: 0.42, radius_m: 0.17}
  - {name: neck,        parent: torso,       offset_m: [0, 0, 0.42],       direction: [0, 0, 1],  length_m: 0.08, radius_m: 0.05}
  - {name: head,        parent: neck,        offset_m: [0, 0, 0.08],       direction: [0, 0, 1],  length_m: 0.23, radius_m: 0.115, shape: sphere}
  - {name: upper_arm_l, parent: torso,       offset_m: [-0.22, 0, 0.38],   direction: [0, 0, -1], length_m: 0.30, radius_m: 0.05}
  - {name: forearm_l,   parent: upper_arm_l, offset_m: [0, 0, -0.30],      direction: [0, 0, -1], length_m: 0.27, radius_m: 0.042}
  - {name: hand_l,      parent: forearm_l,   offset_m: [0, 0, -0.27],      direction: [0, 0, -1], length_m: 0.09, radius_m: 0.045, shape: sphere}
  - {name: upper_arm_r, parent: torso,       offset_m: [0.22, 0, 0.38],    direction: [0, 0, -1], length_m: 0.30, radius_m: 0.05}
  - {name: forearm_r,   parent: upper_arm_r, offset_m: [0, 0, -0.30],      direction: [0, 0, -1], length_m: 0.27, radius_m: 0.042}
  - {name: hand_r,      parent: forearm_r,   offset_m: [0, 0, -0.27],      direction: [0, 0, -1], length_m: 0.09, radius_m: 0.045, shape: sphere}
  - {name: thigh_l,     parent: pelvis,      offset_m: [-0.10, 0, 0],      direction: [0, 0, -1], length_m: 0.45, radius_m: 0.075}
  - {name: shin_l,      parent: thigh_l,     offset_m: [0, 0, -0.45],      direction: [0, 0, -1], length_m: 0.43, radius_m: 0.055}
  - {name: foot_l,      parent: shin_l,      offset_m: [0, 0, -0.43],      direction: [0, 1, 0],  length_m: 0.22, radius_m: 0.05}
  - {name: thigh_r,     parent: pelvis,      offset_m: [0.10, 0, 0],       direction: [0, 0, -1], length_m: 0.45, radius_m: 0.075}
  - {name: shin_r,      parent: thigh_r,     offset_m: [0, 0, -0.45],      direction: [0, 0, -1], length_m: 0.43, radius_m: 0.055}
  - {name: foot_r,      parent: shin_r,      offset_m: [0, 0, -0.43],      direction: [0, 1, 0],  length_m: 0.22, radius_m: 0.05}
