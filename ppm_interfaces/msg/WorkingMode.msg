# Working mode: the branch of each square root of the inverse kinematics.
# Each field is +1 or -1 (the paper's sign in front of the root).

int8 u  # branch of y2 in Eq. (15)
int8 w  # branch of zc3 (height of C3) in Eq. (17)
int8 v  # branch of y3 in Eq. (16)
