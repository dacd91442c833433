# Numerical example of Section 4.3 of Shen, Du, Chablat, Li, Wu: "A new 3-DOF 2T1R parallel
# mechanism: topology design and kinematics" (ASME IDETC 2023). Lengths in millimetres.
name: paper_example
description: >-
  Section 4.3 example (Tables 1 and 2). Default modes are the starred solutions:
  Table 1 (m, n, q) = (+1, +1, -1) and Table 2 (u, w, v) = (+1, -1, -1).
length_unit: mm
links:
  a: 300.0     # half the distance between the two rails
  l1: 100.0    # A_i B_i, height of the rail blocks
  l2: 200.0    # B1C1 = C1D, knee of chain A
  l3: 160.0    # DE = EC2
  l4: 400.0    # B2C2
  l5: 320.0    # B3C3, parallelogram leg of loop II
  l6: 240.0    # C3F
  l7: 500.0    # EF, platform bar
joint_limits:  # slider strokes [lower, upper]
  y1: [-800.0, 800.0]
  y2: [-800.0, 800.0]
  y3: [-800.0, 800.0]
assembly_mode: {m: 1, n: 1, q: -1}
working_mode: {u: 1, w: -1, v: -1}
named_poses:   # y, z [mm]; beta [rad]
  home: {y: 0.0, z: 400.0, beta: 0.15}
  pick: {y: -84.59, z: 428.72, beta: 0.3045}       # Table 2's pose (Fig. 5(A), Fig. 6(B))
  chute_left: {y: -84.59, z: 450.0, beta: 0.30}    # tilt to the positive side
  chute_right: {y: -84.59, z: 450.0, beta: -0.18}  # tilt to the negative side
singularity_thresholds:  # lengths [mm], parallel_theta [rad]
  warn: {serial_leg2: 30.0, serial_leg3: 30.0, serial_c3f: 30.0, parallel_leg2: 30.0,
         parallel_leg3: 30.0, parallel_theta: 0.25, knee: 30.0, stroke: 10.0}
  reject: {serial_leg2: 10.0, serial_leg3: 10.0, serial_c3f: 10.0, parallel_leg2: 10.0,
           parallel_leg3: 10.0, parallel_theta: 0.2, knee: 10.0, stroke: 2.0}
