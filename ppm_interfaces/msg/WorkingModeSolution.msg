# One of the eight inverse kinematics solutions of a pose.

WorkingMode mode   # IK branches (u, w, v) of this solution
bool real          # false when this branch has no real solution for the pose
float64[3] joints  # [m] slider positions y1, y2, y3; NaN when not real
