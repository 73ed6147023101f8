"""The paper's numbers, quoted: each constant holds one table (or sentence) of Lee, Kim & Kim (2017).

The report prints them beside its own measurements and never uses them as
results. The mappings are read-only (:class:`types.MappingProxyType`); each
constant's comment says where in the paper it comes from.

Examples
--------
>>> from mmbvel.report import PAPER_TABLE_II, PAPER_VC_KMH
>>> PAPER_VC_KMH
25.0
>>> PAPER_TABLE_II["weighted"]
(0.98, 0.9)
"""

from __future__ import annotations

from types import MappingProxyType

__all__ = [
    "PAPER_VC_KMH",
    "PAPER_TABLE_I",
    "PAPER_TABLE_II",
    "PAPER_TABLE_II_NAMES",
    "PAPER_TABLE_III",
    "PAPER_TABLE_IV",
    "PAPER_TABLE_V",
    "PAPER_TABLE_VI",
    "PAPER_TABLE_VI_DISTANCE_M",
    "PAPER_FIG13",
]

#: Sec. V-A: "In the experiment, we fixed the modulation speed to 25 km/h."
PAPER_VC_KMH = 25.0

#: Table I (Sec. V-C), calculation time on a 256 x 192 frame: (CPU, method, operating system, average time in ms).
PAPER_TABLE_I = (
    ("Qualcomm MSM8974 Snapdragon 800", "MMB", "Android 5.0", 22.5),
    ("Qualcomm MSM8996 Snapdragon 820", "MMB", "Android 6.0", 13.4),
    ("Samsung Exynos5422", "MMB", "Ubuntu 15.04", 15.2),
    ("Intel i7-6700HQ", "MMB", "Windows 7 64 bit", 6.3),
    ("Intel i7-6700HQ", "Libviso2", "Windows 7 64 bit", 32.3),
)

#: Table II, comparison of the regression techniques: method -> (average error, standard deviation of
#: error), km/h. Keys are this project's method names for the paper's "Regression", "Boundary
#: constraints", "Weighted regression" and "Combination".
PAPER_TABLE_II = MappingProxyType({
    "regression": (1.61, 1.38),
    "constrained": (1.38, 1.05),
    "weighted": (0.98, 0.90),
    "combined": (0.94, 0.88),
})

#: Table II, the row names the paper gives the methods of :data:`PAPER_TABLE_II`.
PAPER_TABLE_II_NAMES = MappingProxyType({
    "regression": "Regression",
    "constrained": "Boundary constraints",
    "weighted": "Weighted regression",
    "combined": "Combination",
})

#: Table III, environmental effects: environment -> (u_true km/h, |e_m1|, |e_m2|, |e_alpha|, |e_beta| in
#: degrees, |e_u|, |e_v| in km/h); v_true taken as zero (coasting without steering).
PAPER_TABLE_III = MappingProxyType({
    "snowy": (20.0, 2.01, 0.56, 0.81, 0.67, 0.58, 0.96),
    "rainy": (68.0, 2.24, 1.30, 0.59, 0.58, 2.00, 4.73),
    "white ground paintings": (41.0, 1.50, 1.60, 0.80, 0.24, 1.20, 0.18),
    "doubled centerline": (22.0, 2.25, 2.51, 0.27, 1.23, 0.21, 0.78),
})

#: Table IV, longitudinal velocity error by speed range (km/h): (average error km/h, standard deviation
#: km/h, average percentage error %).
PAPER_TABLE_IV = MappingProxyType({
    (0, 20): (0.35, 0.33, 1.72),
    (20, 40): (0.73, 0.23, 2.01),
    (40, 60): (0.97, 0.36, 2.15),
    (60, 80): (1.42, 0.50, 2.03),
    (80, 100): (2.13, 0.95, 2.35),
})

#: Table V, lateral velocity error with the camera rotated by theta_offset (deg): (average velocity error
#: km/h, its standard deviation km/h, average side-slip angle error deg, its standard deviation deg).
PAPER_TABLE_V = MappingProxyType({
    0: (0.35, 0.31, 0.46, 0.39),
    5: (0.46, 0.32, 0.60, 0.35),
    10: (0.69, 0.51, 0.46, 0.38),
    15: (0.83, 0.73, 0.28, 0.21),
})

#: Table VI, dead reckoning on the urban drive of 2.95 km: method -> (average error, RMSE, maximum error), m.
PAPER_TABLE_VI = MappingProxyType({
    "MMB": (3.24, 3.91, 8.0),
    "MVO": (24.22, 31.59, 82.0),
    "SVO": (4.88, 5.61, 12.0),
    "Encoder": (5.88, 7.35, 18.0),
})

#: Table VI, its title: "travel distance: 2.95 km", m.
PAPER_TABLE_VI_DISTANCE_M = 2950.0

#: Sec. IV / Fig. 13: roll vibration from 0.3 to 2.7 deg and 600 to 11 400 r/min at u = 30 km/h, no side-slip.
PAPER_FIG13 = MappingProxyType({"amplitude_deg": (0.3, 2.7), "frequency_rpm": (600.0, 11400.0), "u_kmh": 30.0})
