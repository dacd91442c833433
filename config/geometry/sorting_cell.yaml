# Sorting cell of Section 6 (Table 3) of Shen, Du, Chablat, Li, Wu: "A new 3-DOF 2T1R parallel
# mechanism: topology design and kinematics" (ASME IDETC 2023). Lengths in millimetres.
#
# Table 3 read with the offset of Section 6 3): "l1 = l0 + l6 = 266" is the height of B1 and B2
# (A1B1 = A2B2), and B3 sits l6 lower, at A3B3 = l0 = 10 mm ("an offset is introduced";
# "the position of A3 depends on the distance between B3 and C3 along z and the length l6").
# With it the paper's task works in the paper's own modes: pick at beta = 0, drop at
# beta = +45 deg (chute_left) and -45 deg (chute_right) without crossing a singularity. The
# reading with all three blocks at l1 is `sorting_cell_as_printed`, where -45 deg is out of
# reach; run `ppm-kinematics sorting-check` for both.
#
# The cell: the conveyor ends at the middle of the rail (pick, y = 0); three chutes on each
# side of the rail at y = -0.5, 0, +0.5 m. Every pose keeps the sliders within +-1.40 m (the
# drives' software limits are +-1.45 m, config/servo.yaml) inside the +-1.5 m strokes.
name: sorting_cell
description: >-
  Table 3 sorting cell with B3 at l0 = 10 mm (Section 6's offset): pick at beta = 0, chutes at
  +45 deg (left, platform low) and -45 deg (right, platform high), three per side along the
  rail; run `ppm-kinematics sorting-check` for the figures.
length_unit: mm
links:
  a: 300.0
  l0: 10.0     # Table 3: l1 = l0 + l6 (checked on load); also the height of B3 (below)
  l2: 335.0    # Eq. (25): a / (cos(1/10) - sin(1/10)), rounded
  l3: 160.0
  l4: 670.0    # Eq. (27): 2a / (cos(1/10) - sin(1/10)), rounded
  l6: 256.0    # Eq. (23): 255.885, rounded up
  l8: 100.0    # stiffness only, no influence on the kinematics
derived:       # Table 3's relations, computed here (and checked if a value is also given)
  l1: l0 + l6          # A1B1 = A2B2 = 266 mm
  b3_height: l0        # A3B3 = 10 mm: B3 is l6 below B1 and B2 (Section 6 3))
  l5: l4
  l7: 2 * a * sqrt(2)
joint_limits:  # slider strokes [lower, upper]
  y1: [-1500.0, 1500.0]
  y2: [-1500.0, 1500.0]
  y3: [-1500.0, 1500.0]
assembly_mode: {m: 1, n: 1, q: -1}
working_mode: {u: 1, w: -1, v: -1}
# y, z [mm]; beta [rad]. Heights: at beta = 0 the platform is usable for z = 276 .. 741 mm;
# at +45 deg only for z = 276 .. 335 (296 .. 335 clear of every warn threshold), at -45 deg
# for z = 876 .. 926 (896 .. 906): the chutes sit in the middle of those windows.
named_poses:
  home: {y: 0.0, z: 700.0, beta: 0.0}
  pick: {y: 0.0, z: 600.0, beta: 0.0}         # conveyor, platform level
# The chutes, in the order the demo cycle visits them (pick -> chute -> pick ...). The driver
# requires chute_left and chute_right; they are the middle chute of each side, listed here.
destinations:
  - {name: chute_left, y: 0.0, z: 316.0, beta: 0.7853981633974483}      # +45 deg (pi/4)
  - {name: chute_right, y: 0.0, z: 901.0, beta: -0.7853981633974483}    # -45 deg
  - {name: chute_left_2, y: 500.0, z: 316.0, beta: 0.7853981633974483}
  - {name: chute_right_2, y: 500.0, z: 901.0, beta: -0.7853981633974483}
  - {name: chute_left_3, y: -500.0, z: 316.0, beta: 0.7853981633974483}
  - {name: chute_right_3, y: -500.0, z: 901.0, beta: -0.7853981633974483}
singularity_thresholds:  # lengths [mm], parallel_theta [rad]
  warn: {serial_leg2: 30.0, serial_leg3: 30.0, serial_c3f: 30.0, parallel_leg2: 30.0,
         parallel_leg3: 30.0, parallel_theta: 0.21, knee: 30.0, stroke: 10.0}
  # parallel_theta: Eq. (22), sin(theta) >= 1/5, i.e. theta >= 0.20136 rad
  reject: {serial_leg2: 10.0, serial_leg3: 10.0, serial_c3f: 10.0, parallel_leg2: 10.0,
           parallel_leg3: 10.0, parallel_theta: 0.2014, knee: 10.0, stroke: 2.0}
