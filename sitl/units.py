"""Multiply-to-SI constants. Unit suffixes appear only at boundaries (tables, wire, CLI)."""

import math

FT_TO_M = 0.3048
M_TO_FT = 1.0 / FT_TO_M
SLUG_TO_KG = 14.593902937206364
SLUG_FT2_TO_KG_M2 = SLUG_TO_KG * FT_TO_M**2
LBF_TO_N = 4.4482216152605
N_TO_LBF = 1.0 / LBF_TO_N
SLUG_FT3_TO_KG_M3 = SLUG_TO_KG / FT_TO_M**3
LBF_FT2_TO_PA = LBF_TO_N / FT_TO_M**2
DEG_TO_RAD = math.pi / 180.0
RAD_TO_DEG = 180.0 / math.pi
# Stevens & Lewis and nlplant use g = 32.17 ft/s^2; the SI plant keeps the same value so
# that it reproduces the reference codes.
G0_MPS2 = 32.17 * FT_TO_M
