"""Unit conversions at the edges (records, tables, plots): SI inside, these named factors out."""

from __future__ import annotations

import math

#: Metres per kilometre.
M_PER_KM = 1000.0
#: Kilograms per tonne.
KG_PER_T = 1000.0
#: Newtons per kilonewton.
N_PER_KN = 1000.0
#: Radians per degree.
RAD_PER_DEG = math.pi / 180.0
