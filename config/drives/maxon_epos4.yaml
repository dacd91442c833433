# maxon EPOS4 (CiA 402 firmware): the units of maxon's firmware documentation.
# Select with `drive_preset: maxon_epos4` in the servo YAML; each axis still gives
# counts_per_revolution (encoder increments per motor revolution: 4 x the encoder's lines
# for a quadrature encoder) and counts_per_metre (increments per metre of travel).
description: >-
  maxon EPOS4: positions in encoder increments, velocities in rpm of the motor shaft
  (0x60A9 = 0x00B44700, checked at bring-up), accelerations in rpm/s
axis_defaults:
  velocity_unit: rpm            # 0x606C, 0x607F, 0x6099
  acceleration_unit: rpm/s      # 0x609A, 0x60C5, 0x6085
