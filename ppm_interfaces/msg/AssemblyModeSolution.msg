# One of the eight forward kinematics solutions of a joint vector.

AssemblyMode mode  # FK branches (m, n, q) of this solution
bool real          # false when this branch has no real solution for the joints
float64 y          # [m] platform reference point E along the rail; NaN when not real
float64 z          # [m] platform reference point E height; NaN when not real
float64 beta       # [rad] platform tilt about the rail-parallel axis through E; NaN when not real
