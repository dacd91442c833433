# Distances of a configuration from each singularity of the mechanism.
# Every margin is >= 0; 0 means singular. (f11 = 2*l3 is constant: no field needed.)

float64 serial_leg2     # [m] |y2 - (y + l3)|: leg B2C2 vertical (g22 = 0), Fig. 7(A)
float64 serial_leg3     # [m] |y - y3|: leg B3C3 vertical (g33 = 0), Fig. 7(C)
float64 serial_c3f      # [m] |zc3 - zF|: C3 level with F (g33 = 0), Fig. 7(B)
float64 parallel_leg2   # [m] |z - l1|: E level with B2 (f22 = 0)
float64 parallel_theta  # [rad] distance of the E-F-C3 angle theta from 0 or pi (f33 = 0), Section 6
float64 knee            # [m] distance of |z - l1| from 0 and from 2*l2: B1, C1, D aligned (not in the Jacobians)
float64 stroke          # [m] smallest distance of a slider from its stroke end
float64 parallel_leg3   # [m] |zc3 - l1|: C3 level with B3, leg B3C3 horizontal (det A = 0; missed by the paper's Section 5)

string nearest  # field name of the nearest singularity (smallest margin / reject threshold)
string level    # 'ok', 'warn' (a margin below its warn threshold), 'reject' (below its reject threshold) or 'undefined' (no configuration: every margin NaN)
