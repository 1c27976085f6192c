"""Fixed constants of the paper's grain model (eqs 11-14) and of gravity."""
GRAVITY_M_PER_S2 = 9.81
ADDED_MASS_COEFFICIENT = 0.5   # C_M
DRAG_COEFFICIENT_INF = 0.4     # C_Dinf
A2 = 3.141592653589793 / 4.0   # 2-D shape factor (projected area = A2 d^2)
A3 = 3.141592653589793 / 6.0   # 3-D shape factor (volume = A3 d^3)
KAWAMURA_K = 2.78
BAGNOLD_A = 0.1
