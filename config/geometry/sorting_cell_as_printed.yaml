# Sorting cell of Section 6 (Table 3) of Shen, Du, Chablat, Li, Wu: "A new 3-DOF 2T1R parallel
# mechanism: topology design and kinematics" (ASME IDETC 2023), read as printed: all three rail
# blocks at l1 = l0 + l6 = 266 mm (the paper's model A_i B_i = l1). Lengths in millimetres.
#
# Kept to show why the shipped `sorting_cell` reads Table 3 with B3 at l0 instead. The paper's
# task is pick at beta = 0 and drop at beta = +/-45 deg. Here only +45 deg is reachable without
# crossing a singularity: -45 deg needs zc3 - z = -856 mm, the legs allow -670 .. +670 mm, so C3
# would have to pass the level of B3 (leg B3C3 horizontal, the parallel singularity
# parallel_leg3). chute_right is therefore -0.45 rad (-25.8 deg), a tilt with every margin above
# its warn threshold at z = 880 mm, NOT -45 deg; the largest such tilt is about -28.2 deg (at
# z = 906 mm). See `ppm-kinematics sorting-check` and docs/paper_findings.md.
name: sorting_cell_as_printed
description: >-
  Table 3 sorting cell as printed (B3 at l1 like B1, B2). chute_left is the paper's +45 deg
  drop; chute_right is limited to -0.45 rad (-25.8 deg) because -45 deg would need C3 below B3
  (leg B3C3 through the horizontal, a parallel singularity); the shipped sorting_cell puts B3
  at l0 and reaches both.
length_unit: mm
links:
  a: 300.0
  l0: 10.0     # Table 3 defines l1 = l0 + l6 (checked on load)
  l2: 335.0    # Eq. (25): a / (cos(1/10) - sin(1/10)), rounded
  l3: 160.0
  l4: 670.0    # Eq. (27): 2a / (cos(1/10) - sin(1/10)), rounded
  l6: 256.0    # Eq. (23): 255.885, rounded up
  l8: 100.0    # stiffness only, no influence on the kinematics
derived:       # Table 3's relations, computed here (and checked if a value is also given)
  l1: l0 + l6
  l5: l4
  l7: 2 * a * sqrt(2)
joint_limits:  # slider strokes [lower, upper]
  y1: [-1500.0, 1500.0]
  y2: [-1500.0, 1500.0]
  y3: [-1500.0, 1500.0]
assembly_mode: {m: 1, n: 1, q: -1}
working_mode: {u: 1, w: -1, v: -1}
named_poses:   # y, z [mm]; beta [rad]
  home: {y: 0.0, z: 700.0, beta: 0.0}
  pick: {y: 0.0, z: 600.0, beta: 0.0}                      # conveyor, platform level
  chute_left: {y: 0.0, z: 500.0, beta: 0.7853981633974483}  # +45 deg (pi/4), as the paper
  chute_right: {y: 0.0, z: 880.0, beta: -0.45}             # paper: -45 deg, not reachable
singularity_thresholds:  # lengths [mm], parallel_theta [rad]
  warn: {serial_leg2: 30.0, serial_leg3: 30.0, serial_c3f: 30.0, parallel_leg2: 30.0,
         parallel_leg3: 30.0, parallel_theta: 0.21, knee: 30.0, stroke: 10.0}
  reject: {serial_leg2: 10.0, serial_leg3: 10.0, serial_c3f: 10.0, parallel_leg2: 10.0,
           parallel_leg3: 10.0, parallel_theta: 0.2, knee: 10.0, stroke: 2.0}
