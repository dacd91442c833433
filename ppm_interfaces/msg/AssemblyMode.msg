# Assembly mode: the branch of each square root of the forward kinematics.
# Each field is +1 or -1 (the paper's sign in front of the root).

int8 m  # branch of z in Eq. (10)
int8 n  # branch of zc3 (height of C3) in Eq. (11)
int8 q  # branch of beta in Eq. (12)
