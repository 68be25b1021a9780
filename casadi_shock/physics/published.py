"""Published data of Heinrich, Noreen and Saari (1975), exactly as printed: no rounding, no re-fitting.

H. G. Heinrich, R. A. Noreen and D. P. Saari, *A Parachute Opening Shock Theory Based on Non-Linear
Time Histories of Inflow Velocity and Projected Area*, University of Minnesota, Technical Report
75-10 AMEL, 1975; where the OCR of the text copy is garbled, docs/explanation/model.md gives the
reading.

* ``COMBINATIONS``: Tables III-VII, the coefficients of a(T) = S_p/S_o and b(T) = v_in*/v in
  ascending powers of T = t/t_f, for the five combinations the report publishes. A power a table
  prints as "-----" is absent: the tuple ends there.
* ``TABLE_II``: Table II, each combination's area curve and the system data (D_o, W, v_s, t_f) its
  inflow function was extracted with.
* ``TABLE_I_CASES``, ``TABLE_I``: Table I, the percent deviation of the calculated from the
  measured F_max, per combination and test case (named by the files in ``problems/``), in the
  package's row-by-row reading (the OCR shifted the row labels by two).
* ``TESTED_DIAMETERS``, ``TESTED_LOADINGS``: the ranges the report's tests span.
"""

import math
from dataclasses import dataclass

__all__ = [
    "Combination",
    "InflowSource",
    "COMBINATIONS",
    "TABLE_II",
    "TABLE_I_CASES",
    "TABLE_I",
    "TESTED_DIAMETERS",
    "TESTED_LOADINGS",
]


@dataclass(frozen=True)
class Combination:
    """One published combination of area and inflow polynomials (Tables III-VII).

    ``area`` holds the coefficients of S_p/S_o and ``inflow`` those of v_in*/v, both in ascending
    powers of T, exactly as tabulated. ``source`` is Table II's description of where the area
    curve and the inflow function came from.
    """

    number: int
    table: str
    area: tuple[float, ...]
    inflow: tuple[float, ...]
    source: str


@dataclass(frozen=True)
class InflowSource:
    """One row of Table II: the area curve, and the data the inflow function was extracted with.

    ``diameter`` is D_o (ft), ``weight`` the suspended weight W (lb), ``velocity`` the snatch
    velocity v_s (ft/s) and ``filling_time`` t_f (s) of the inflow extraction.
    """

    area_curve: str
    diameter: float | None
    weight: float | None
    velocity: float | None
    filling_time: float | None


# --------------------------------------------------------------------------------------------
# Table II. Area and inflow function descriptions for combinations shown in Table I.
# --------------------------------------------------------------------------------------------

_TEST44 = "Measured - Test 44 (28 ft, 440 lb, 255 ft/sec, t_f = 0.93 sec)"
_TUNNEL_50 = "Wind Tunnel Average - Model Parachute (3 ft, 0.5 lb, 50 ft/sec, t_f = 0.344 sec)"

TABLE_II: dict[int, InflowSource] = {
    1: InflowSource(_TEST44, 28.0, 203.0, 255.0, 0.92),
    2: InflowSource(
        "Measured - Test 1 (28 ft, 200 lb, 225 ft/sec, t_f = 1.025 sec)", 28.0, 203.0, 225.0, 1.025
    ),
    3: InflowSource(
        "Measured - Test 9 (28 ft, 200 lb, 306 ft/sec, t_f = 0.613 sec)", 28.0, 220.0, 306.0, 0.613
    ),
    4: InflowSource(_TEST44, 28.0, 203.0, 225.0, 0.93),
    5: InflowSource(_TEST44, 28.0, 439.0, 255.0, 0.93),
    6: InflowSource(_TUNNEL_50, 3.0, 0.5, 70.0, 0.21),
    7: InflowSource(_TUNNEL_50, 3.0, 0.5, 70.0, 0.344),
    8: InflowSource(_TUNNEL_50, 3.0, 0.5, 50.0, 0.344),
    9: InflowSource(
        "Wind Tunnel Average - Model Parachute (3 ft, 0.5 lb, 70 ft/sec, t_f = 0.21 sec)",
        3.0,
        0.5,
        70.0,
        0.21,
    ),
    10: InflowSource(
        "Wind Tunnel Average - Model Parachute (3 ft, 0.5 lb, 85 ft/sec, t_f = 0.14 sec)",
        3.0,
        0.5,
        85.0,
        0.14,
    ),
    # Not extracted from one test: Table II prints "Empirical Function" beside 64, 2200, 205, 2.94,
    # read as built around the G-12D case and its average t_f (model.md; Section IV, Appendix).
    11: InflowSource(
        "Empirical Function (Figs 18 and 19), built around the 64 ft G-12D parachute "
        "(64 ft, 2200 lb, 205 ft/sec, t_f = 2.94 sec)",
        64.0,
        2200.0,
        205.0,
        2.94,
    ),
}


# --------------------------------------------------------------------------------------------
# Tables III-VII. Coefficients of T^n for the polynomial approximations to the area and inflow
# functions ("numerical inputs for computer calculation"), n = 0, 1, 2, ...
# --------------------------------------------------------------------------------------------

# The area function of combinations 1, 4 and 5 (Tables IV-VI print the same digits: the measured
# area curve of Test 44). Powers 8 to 10 are "-----" in all three tables.
_AREA_TEST44: tuple[float, ...] = (
    0.0085739969,
    -0.3142731955,
    6.3387516302,
    -37.0038652454,
    104.764925497,
    -154.8224168382,
    114.8199749927,
    -33.3718099606,
)

COMBINATIONS: dict[int, Combination] = {
    1: Combination(
        number=1,
        table="Table IV",
        area=_AREA_TEST44,
        inflow=(
            6.84209453,
            -123.8394952045,
            1135.0720745963,
            -6430.731274966,
            23432.3178700899,
            -55290.2921097623,
            84389.7972216229,
            -82060.9779314171,
            48718.4278991739,
            -15967.8323568559,
            2191.5147999854,
        ),
        source=(
            "Table II, combination 1: area curve Measured - Test 44 (28 ft, 440 lb, 255 ft/sec, "
            "t_f = 0.93 sec); inflow function extracted with D_o = 28 ft, W = 203 lb, "
            "v_s = 255 ft/sec, t_f = 0.92 sec"
        ),
    ),
    4: Combination(
        number=4,
        table="Table V",
        area=_AREA_TEST44,
        inflow=(
            7.6102494894,
            -137.8804577755,
            1262.5925586515,
            -7164.1424886181,
            26219.421218405,
            -62319.4219520669,
            96114.9720397033,
            -94799.4705938455,
            57370.0070345635,
            -19300.8977513466,
            2747.4930266612,
        ),
        source=(
            "Table II, combination 4: area curve Measured - Test 44 (28 ft, 440 lb, 255 ft/sec, "
            "t_f = 0.93 sec); inflow function extracted with D_o = 28 ft, W = 203 lb, "
            "v_s = 225 ft/sec, t_f = 0.93 sec"
        ),
    ),
    5: Combination(
        number=5,
        table="Table VI",
        area=_AREA_TEST44,
        inflow=(
            6.6577605215,
            -119.2167880803,
            1081.9969705553,
            -6136.8437811568,
            22643.3875232526,
            -54643.8108733129,
            86082.7160893832,
            -87234.6065837992,
            54590.095479002,
            -19136.4518430873,
            2866.2244175343,
        ),
        source=(
            "Table II, combination 5: area curve Measured - Test 44 (28 ft, 440 lb, 255 ft/sec, "
            "t_f = 0.93 sec); inflow function extracted with D_o = 28 ft, W = 439 lb, "
            "v_s = 255 ft/sec, t_f = 0.93 sec"
        ),
    ),
    # Table VII's inflow column prints "-----" for n = 10.
    6: Combination(
        number=6,
        table="Table VII",
        area=(
            0.0,
            0.2587228945,
            -6.7185301374,
            74.4319328532,
            -417.6595768408,
            1423.0523996844,
            -3110.5320124241,
            4361.9076977697,
            -3771.3389266408,
            1822.0746849681,
            -375.012364099,
        ),
        inflow=(
            -2.9633770181,
            212.2913975,
            -2572.9163183196,
            14896.5925286787,
            -50085.2323580175,
            104458.8079783111,
            -136903.029764805,
            109598.5899542635,
            -48932.3026501951,
            9330.3670098386,
        ),
        source=(
            "Table II, combination 6: area curve Wind Tunnel Average - Model Parachute (3 ft, 0.5 lb, "
            "50 ft/sec, t_f = 0.344 sec); inflow function extracted with D_o = 3 ft, W = 0.5 lb, "
            "v_s = 70 ft/sec, t_f = 0.21 sec"
        ),
    ),
    # Table III's area column prints "-----" for n = 10.
    11: Combination(
        number=11,
        table="Table III",
        area=(
            0.0,
            0.2971001416,
            -6.5123855649,
            73.2524253316,
            -377.1619626323,
            1048.4266537647,
            -1682.6596027555,
            1561.9500310581,
            -778.5894164219,
            161.4535189751,
        ),
        inflow=(
            5.2738316591,
            -68.0062803176,
            398.9198845511,
            -789.1636783155,
            -3727.8438477437,
            27891.6563064437,
            -78666.2022355702,
            121237.1222637268,
            -107103.9511908507,
            50971.3938078692,
            -10148.8700778727,
        ),
        source=(
            "Table II, combination 11: Empirical Function (Figs 18 and 19), not extracted from "
            "a single test; built around the 64 ft G-12D case (the package's reading of Table II: "
            "D_o = 64 ft, W = 2200 lb, v_s = 205 ft/sec, average t_f = 2.94 sec)"
        ),
    ),
}


# --------------------------------------------------------------------------------------------
# Table I. Percent deviation from measured maximum forces, F_max, for various area-time and
# inflow-time functions (the package's row-by-row reading).
# --------------------------------------------------------------------------------------------

# Columns of Table I, in the report's order, named by the stems of the files in problems/:
# 3 ft model (W = 0.5 lb) at 50, 70, 85 ft/s; 28 ft (W = 200 lb) at 225, 306 ft/s; 28 ft
# (W = 440 lb) at 255, 272, 275 ft/s; 64 ft (W = 2200 lb) at 205*, 240* ft/s; 100 ft with
# 4550 lb at 184* ft/s and 5410 lb at 156* ft/s (* = averages of tests).
TABLE_I_CASES: tuple[str, ...] = (
    "model-3ft-test02-50fps",
    "model-3ft-test06-70fps",
    "model-3ft-test10-85fps",
    "c9-28ft-test01-225fps",
    "c9-28ft-test09-306fps",
    "c9-28ft-test44-255fps",
    "c9-28ft-test39-272fps",
    "c9-28ft-test43-275fps",
    "g12d-64ft-205fps",
    "g12d-64ft-240fps",
    "g11a-100ft-4550lb-184fps",
    "g11a-100ft-5410lb-156fps",
)

TABLE_I: dict[int, tuple[int, ...]] = {
    1: (-3, 16, -11, -23, -25, 93, 106, 72, 4, 8, 1, 16),
    2: (15, 1, -22, -5, 9, 70, 81, 51, 17, 17, -12, 26),
    3: (18, 42, 10, 11, 11, 142, 158, 116, 29, 28, -8, 34),
    4: (0, 20, -8, -17, -18, 100, 114, 79, 1, 10, 2, 17),
    5: (-40, -35, -52, -50, -56, -5, 2, -17, 19, -7, -9, -4),
    6: (-4, 12, -15, -36, -39, 78, 90, 58, -8, 3, -20, 10),
    7: (-40, -37, -54, -53, -59, -11, -5, -23, -28, -24, -33, -8),
    8: (-23, -14, -36, -45, -50, 29, 39, 14, -19, -11, -27, 1),
    9: (21, -9, -31, -30, -35, 43, 53, 26, 0, 12, -14, -1),
    10: (-12, 5, -19, -16, -21, 77, 89, 57, 22, 40, 7, 16),
    11: (17, 39, 7, -22, -24, 128, 144, 103, 1, 17, -2, 17),
}

# The ranges the report's tests span (Tables I and II, the figures' captions): canopies of 3 to
# 100 ft (at snatch speeds of 50 to 306 ft/s), and canopy loadings W/S_o from the 0.5 lb models on
# 3 ft canopies (0.0707 lb/ft^2) to the 439 lb loads on 28 ft ones (0.713 lb/ft^2).
TESTED_DIAMETERS = (3.0, 100.0)  # ft
TESTED_LOADINGS = (0.5 / (math.pi * 3.0**2 / 4), 439.0 / (math.pi * 28.0**2 / 4))  # lb/ft^2
