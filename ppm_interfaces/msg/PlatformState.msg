# State of the whole mechanism: pose, joints, modes, singularity margins and drives.

std_msgs/Header header               # stamp of the joint measurement; frame of the pose
float64 y                            # [m] platform reference point E along the rail
float64 z                            # [m] platform reference point E height
float64 beta                         # [rad] platform tilt about the rail-parallel axis through E
float64[3] joints                    # [m] slider positions y1, y2, y3
float64[3] joint_velocities          # [m/s] slider velocities
AssemblyMode assembly_mode           # FK branches of the current pose
WorkingMode working_mode             # IK branches of the current pose
SingularityMargins margins           # distances from the singularities
DriveState[] drives                  # one entry per slider drive (empty without drives)
