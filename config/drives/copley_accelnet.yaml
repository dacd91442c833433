# Copley Controls Accelnet (CANopen): the units of Copley's CANopen programmer's manual.
# Select with `drive_preset: copley_accelnet` in the servo YAML.  The drive has no 0x60A9:
# the master cannot check these units on the bus, so they come from the manual only.
description: >-
  Copley Accelnet: positions in encoder counts, velocities in 0.1 counts/s, accelerations
  in 10 counts/s^2
axis_defaults:
  velocity_unit: 0.1 counts/s       # 0x606C, 0x607F, 0x6099
  acceleration_unit: 10 counts/s^2  # 0x609A, 0x60C5, 0x6085
