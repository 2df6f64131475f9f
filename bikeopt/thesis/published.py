"""The thesis's published values: the one transcription that bikeopt, its data generator and
its tests use.

Values as printed in the thesis (``/work/shared/thesis``): gains in N m s/rad (rate gains),
N m/rad (angle gains) or - (``K_Tdelta``), CVs of eq. 3.16 in units of 1e-4, VAFs (energy form,
eq. 3.13) in percent. ``None`` marks a cell printed as "-" (a gain removed from the model, or a
value missing from the printed table).

Tables 3.2-3.4 list, per speed and gain, ``(value, CV)`` for the three model conditions of 3.2.3
in the printed column order: haptics on with ``T_delta`` feedback (``haptics-on``), haptics on
without it (``no-torque-feedback``), haptics off with it (``haptics-off``); VAF rows list one
value per condition.

Tables 3.5 (Whipple parameters) and 3.6 (the steer-by-wire bicycle's canonical matrices) are
here too: the model presets are built from them.

This module holds data only and imports nothing from bikeopt, so every layer may use it.

Two tables needed reading: the extracted text of Table D.1 shifts the row labels by one
(``K_phi`` printed beside the roll-rate gain, a blank label beside ``K_Tdelta``); the values are
taken in the canonical gain order of docs/conventions.md, which is also the pattern of Table 3.4
(roll angle gain at its bound, heading gain near -90 at 2.8 m/s). Its 5.7 m/s roll-rate gain
and CV are missing from the printed text. Table 4.1's column labels repeat symbols; its columns
are, in order, ``K_phidot, K_deltadot, K_phi, K_delta, K_Tdelta, K_int_deltadot, K_int_delta``
(the order fixed by docs/conventions.md and :data:`bikeopt.data.population.STEERING_GAINS`).
"""

from __future__ import annotations

from bikeopt.errors import BikeoptInputError

LATERAL_GAINS = ("K_phidot", "K_deltadot", "K_phi", "K_delta", "K_psi", "K_Tdelta")
MODEL_CONDITIONS = ("haptics-on", "no-torque-feedback", "haptics-off")
"""The model conditions of chapter 3, in the column order of Tables 3.2-3.4."""
VAF_CHANNELS = ("phi", "delta", "psi")


def _lateral(printed: dict) -> dict:
    """Printed rows -> ``{condition: {speed: {"value": {gain: v}, "cv": {gain: cv},
    "vaf": {channel: v}}}}``."""
    table = {c: {} for c in MODEL_CONDITIONS}
    for speed, rows in printed.items():
        for k, cond in enumerate(MODEL_CONDITIONS):
            table[cond][speed] = {
                "value": {g: rows[g][2 * k] for g in LATERAL_GAINS},
                "cv": {g: rows[g][2 * k + 1] for g in LATERAL_GAINS},
                "vaf": {c: rows[f"VAF_{c}"][k] for c in VAF_CHANNELS}}
    return table


TABLE_3_1 = {
    2.5: {"phi": 69.86, "delta": 90.39, "psi": 91.73},
    3.7: {"phi": 72.40, "delta": 80.02, "psi": 96.18},
    4.4: {"phi": 70.51, "delta": 95.32, "psi": 87.78},
    5.6: {"phi": 73.76, "delta": 85.28, "psi": 91.18},
}
"""Table 3.1: VAFs [%] of the VDROP model (training estimates, haptics on with torque feedback)
against the non-parametric outputs of the validation subset's median rider, by the validation
runs' speed [m/s]."""

TABLE_3_2 = _lateral({
    2.8: {
        "K_phidot":   (-77.17, 114.86,   -22.46, 29.77,   -115.36, 213.52),
        "K_deltadot": (2.26, 73.57,   2.58, 18.93,   8.76, 187.30),
        "K_phi":      (-164.88, 132.25,   -24.50, 73.14,   -248.24, 217.05),
        "K_delta":    (32.75, 150.14,   3.76, 140.96,   29.67, 215.07),
        "K_psi":      (-63.22, 133.29,   -9.85, 53.71,   -93.44, 223.02),
        "K_Tdelta":   (3.51, 176.20,   None, None,   7.53, 223.83),
        "VAF_phi":    (77.80, 82.79, 78.37),
        "VAF_delta":  (98.34, 79.19, 98.20),
        "VAF_psi":    (93.46, 93.51, 93.74),
    },
    3.6: {
        "K_phidot":   (-109.94, 146.98,   -21.30, 35.99,   -78.28, 61.00),
        "K_deltadot": (8.22, 139.00,   3.30, 24.78,   9.09, 51.11),
        "K_phi":      (-248.47, 147.39,   -34.64, 71.54,   -229.14, 84.40),
        "K_delta":    (50.78, 147.72,   6.48, 130.57,   53.16, 92.96),
        "K_psi":      (-132.13, 152.08,   -17.74, 61.92,   -103.75, 74.49),
        "K_Tdelta":   (4.52, 167.24,   None, None,   6.89, 64.17),
        "VAF_phi":    (79.92, 85.93, 80.89),
        "VAF_delta":  (98.83, 86.40, 97.08),
        "VAF_psi":    (95.33, 97.95, 95.15),
    },
    4.7: {
        "K_phidot":   (-92.50, 117.34,   -27.29, 46.40,   -102.63, 40.87),
        "K_deltadot": (4.81, 183.05,   4.25, 41.56,   11.24, 28.38),
        "K_phi":      (-183.03, 135.64,   -38.17, 76.43,   -249.74, 74.10),
        "K_delta":    (22.57, 237.51,   2.65, 591.87,   63.36, 88.33),
        "K_psi":      (-165.42, 126.89,   -33.78, 63.74,   -188.67, 58.81),
        "K_Tdelta":   (3.42, 174.23,   None, None,   8.98, 13.88),
        "VAF_phi":    (77.03, 83.06, 78.60),
        "VAF_delta":  (97.57, 80.27, 95.57),
        "VAF_psi":    (91.41, 97.03, 92.48),
    },
    5.7: {
        "K_phidot":   (-83.90, 117.61,   -31.12, 43.99,   -76.30, 47.12),
        "K_deltadot": (5.83, 142.87,   5.58, 40.62,   10.91, 30.23),
        "K_phi":      (-166.08, 127.89,   -43.64, 67.14,   -208.33, 83.09),
        "K_delta":    (14.85, 98.10,   1.14, 1836.39,   79.44, 75.47),
        "K_psi":      (-186.77, 128.56,   -49.82, 52.31,   -176.96, 69.82),
        "K_Tdelta":   (3.24, 185.07,   None, None,   8.45, 29.67),
        "VAF_phi":    (79.17, 84.03, 80.30),
        "VAF_delta":  (97.51, 84.09, 94.71),
        "VAF_psi":    (90.97, 96.41, 91.56),
    },
})
"""Table 3.2: zero delay model, median rider of the training subset."""

TABLE_3_3 = _lateral({
    2.8: {
        "K_phidot":   (-68.53, 38.72,   -14.93, 37.52,   -28.19, 35.15),
        "K_deltadot": (2.09, 110.32,   2.30, 32.17,   2.65, 13.18),
        "K_phi":      (-146.29, 72.07,   -16.98, 92.51,   -79.20, 78.41),
        "K_delta":    (22.18, 95.38,   4.62, 103.75,   10.51, 93.36),
        "K_psi":      (-40.34, 56.18,   -3.78, 116.84,   -14.53, 67.08),
        "K_Tdelta":   (3.52, 64.80,   None, None,   2.59, 29.48),
        "VAF_phi":    (81.15, 69.61, 80.01),
        "VAF_delta":  (93.43, 23.34, 66.84),
        "VAF_psi":    (93.78, 69.67, 83.30),
    },
    3.6: {
        "K_phidot":   (-51.02, 56.62,   -15.40, 55.90,   -21.25, 51.31),
        "K_deltadot": (2.50, 170.45,   2.81, 50.20,   2.79, 17.72),
        "K_phi":      (-120.51, 85.28,   -22.82, 102.83,   -76.41, 90.89),
        "K_delta":    (16.58, 153.27,   3.94, 243.76,   17.14, 84.92),
        "K_psi":      (-43.06, 79.41,   -7.37, 147.32,   -13.30, 103.52),
        "K_Tdelta":   (3.42, 62.79,   None, None,   3.09, 21.20),
        "VAF_phi":    (82.85, 79.48, 73.14),
        "VAF_delta":  (91.63, 53.29, 52.83),
        "VAF_psi":    (95.10, 84.88, 71.58),
    },
    4.7: {
        "K_phidot":   (-51.78, 64.60,   -19.26, 349.70,   -14.88, 55.92),
        "K_deltadot": (2.75, 160.68,   4.42, 438.96,   3.04, 20.62),
        "K_phi":      (-136.22, 105.15,   -27.02, 111.78,   -48.91, 115.90),
        "K_delta":    (3.21, 1156.00,   0.01, 492609.67,   16.01, 99.26),
        "K_psi":      (-64.43, 87.60,   -14.29, 412.99,   -10.82, 119.48),
        "K_Tdelta":   (3.70, 63.91,   None, None,   2.61, 30.62),
        "VAF_phi":    (77.86, 71.14, 63.73),
        "VAF_delta":  (81.63, 36.19, 15.61),
        "VAF_psi":    (90.32, 80.57, 55.71),
    },
    5.7: {
        "K_phidot":   (-38.58, 136.91,   -19.65, 110.85,   -10.10, 62.29),
        "K_deltadot": (1.13, 2085.75,   5.42, 128.32,   3.08, 21.38),
        "K_phi":      (-120.59, 120.57,   -33.34, 117.63,   -30.95, 133.76),
        "K_delta":    (0.00, 3969013.40,   0.01, 280859.33,   18.46, 79.69),
        "K_psi":      (-60.65, 95.03,   -19.20, 183.00,   -8.17, 131.56),
        "K_Tdelta":   (4.27, 191.50,   None, None,   2.58, 26.58),
        "VAF_phi":    (73.65, 70.08, 49.58),
        "VAF_delta":  (77.99, 40.64, None),
        "VAF_psi":    (84.32, 79.50, 39.90),
    },
})
"""Table 3.3: variable delay model, median rider of the training subset."""

TABLE_3_4 = _lateral({
    2.8: {
        "K_phidot":   (-111.62, 152.10,   -22.44, 28.45,   -123.53, 27.90),
        "K_deltadot": (1.80, 234.11,   2.62, 14.59,   8.62, 35.62),
        "K_phi":      (-248.74, 151.15,   -24.17, 84.44,   -239.60, 18.65),
        "K_delta":    (45.60, 150.24,   4.05, 147.97,   22.82, 90.52),
        "K_psi":      (-94.18, 156.50,   -9.03, 65.63,   -91.07, 14.16),
        "K_Tdelta":   (4.66, 170.99,   None, None,   7.93, 27.78),
        "VAF_phi":    (78.80, 82.33, 80.67),
        "VAF_delta":  (98.21, 68.99, 97.59),
        "VAF_psi":    (94.04, 90.77, 94.95),
    },
    3.6: {
        "K_phidot":   (-94.83, 125.80,   -22.08, 33.58,   -97.15, 115.92),
        "K_deltadot": (3.33, 404.51,   3.34, 17.01,   9.68, 75.60),
        "K_phi":      (-249.80, 64.02,   -37.61, 80.02,   -249.84, 214.29),
        "K_delta":    (58.12, 63.15,   7.44, 140.22,   50.23, 247.35),
        "K_psi":      (-125.36, 97.89,   -17.72, 66.95,   -119.20, 160.68),
        "K_Tdelta":   (4.24, 91.84,   None, None,   7.57, 95.88),
        "VAF_phi":    (81.66, 86.50, 83.35),
        "VAF_delta":  (97.33, 79.27, 96.15),
        "VAF_psi":    (96.13, 96.97, 96.80),
    },
    4.7: {
        "K_phidot":   (-120.38, 145.55,   -27.59, 56.00,   -164.59, 112.31),
        "K_deltadot": (0.24, 4252.46,   4.15, 59.72,   22.39, 106.46),
        "K_phi":      (-249.40, 133.42,   -37.98, 90.28,   -249.82, 107.93),
        "K_delta":    (29.49, 210.73,   2.67, 665.03,   14.70, 649.60),
        "K_psi":      (-222.31, 143.06,   -31.24, 81.57,   -209.12, 111.47),
        "K_Tdelta":   (5.75, 141.98,   None, None,   13.87, 78.12),
        "VAF_phi":    (79.21, 81.88, 80.97),
        "VAF_delta":  (97.07, 70.43, 90.44),
        "VAF_psi":    (92.97, 95.43, 95.93),
    },
    5.7: {
        "K_phidot":   (-83.24, 24.27,   -27.53, 46.08,   -146.38, 35.81),
        "K_deltadot": (0.65, 1394.64,   4.31, 43.06,   28.45, 31.76),
        "K_phi":      (-169.81, 13.03,   -44.71, 92.82,   -246.85, 116.80),
        "K_delta":    (8.29, 278.33,   4.13, 493.77,   29.42, 401.88),
        "K_psi":      (-185.36, 6.72,   -43.34, 72.02,   -211.40, 56.88),
        "K_Tdelta":   (4.49, 72.85,   None, None,   15.81, 10.28),
        "VAF_phi":    (82.35, 85.06, 80.57),
        "VAF_delta":  (96.12, 75.40, 87.27),
        "VAF_psi":    (93.83, 97.03, 93.59),
    },
})
"""Table 3.4: VDROP model, median rider of the training subset."""

TABLE_D_1 = {
    2.8: {"value": {"K_phidot": -94.37, "K_deltadot": None, "K_phi": -249.85, "K_delta": 53.69,
                    "K_psi": -88.83, "K_Tdelta": 4.82},
          "cv": {"K_phidot": 66.88, "K_deltadot": None, "K_phi": 53.30, "K_delta": 42.89,
                 "K_psi": 60.95, "K_Tdelta": 66.41},
          "vaf": {"phi": 79.36, "delta": 97.40, "psi": 94.28}},
    3.6: {"value": {"K_phidot": -76.35, "K_deltadot": None, "K_phi": -249.84, "K_delta": 67.47,
                    "K_psi": -115.48, "K_Tdelta": 4.51},
          "cv": {"K_phidot": 128.90, "K_deltadot": None, "K_phi": 105.40, "K_delta": 92.39,
                 "K_psi": 124.48, "K_Tdelta": 126.15},
          "vaf": {"phi": 80.90, "delta": 97.13, "psi": 95.33}},
    4.7: {"value": {"K_phidot": -119.44, "K_deltadot": None, "K_phi": -249.98, "K_delta": 30.59,
                    "K_psi": -221.80, "K_Tdelta": 5.80},
          "cv": {"K_phidot": 141.14, "K_deltadot": None, "K_phi": 129.63, "K_delta": 108.31,
                 "K_psi": 141.62, "K_Tdelta": 134.27},
          "vaf": {"phi": 79.21, "delta": 97.07, "psi": 92.96}},
    5.7: {"value": {"K_phidot": None, "K_deltadot": None, "K_phi": -227.62, "K_delta": 8.17,
                    "K_psi": -248.72, "K_Tdelta": 6.08},
          "cv": {"K_phidot": None, "K_deltadot": None, "K_phi": 122.66, "K_delta": 520.30,
                 "K_psi": 133.19, "K_Tdelta": 129.43},
          "vaf": {"phi": 81.13, "delta": 96.99, "psi": 92.74}},
}
"""Table D.1: VDROP with the steer-rate pathway removed (``K_deltadot`` = 0), haptics on with
torque feedback, median rider of the training subset."""

STEERING_GAINS = ("K_phidot", "K_deltadot", "K_phi", "K_delta", "K_Tdelta", "K_int_deltadot",
                  "K_int_delta")

TABLE_4_1 = {
    #      K_phidot          K_deltadot     K_phi             K_delta         K_Tdelta
    #      K_int_deltadot    K_int_delta    (mean, standard deviation) over 14 riders
    2.68: ((-55.10, 24.88), (1.66, 1.72), (-89.90, 114.97), (6.60, 8.14), (-0.99, 0.29),
           (10.14, 2.57), (25.89, 24.41)),
    3.68: ((-37.16, 12.15), (3.81, 2.04), (-48.48, 14.75), (8.82, 8.94), (-1.04, 0.05),
           (9.54, 2.72), (30.19, 9.36)),
    4.49: ((-29.57, 8.52), (4.27, 1.25), (-43.72, 17.69), (12.13, 11.47), (-1.02, 0.08),
           (8.97, 2.61), (39.82, 14.24)),
    5.63: ((-23.72, 7.26), (5.67, 2.51), (-37.68, 16.46), (13.40, 14.29), (-1.00, 0.08),
           (7.79, 2.47), (52.89, 15.44)),
}
"""Table 4.1: mean and standard deviation of the cocontraction model's gains over the 14
riders, per speed [m/s]; tuples in :data:`STEERING_GAINS` order."""


TABLE_3_5 = {
    "w": 1.03, "c": 0.0665, "lam": 0.3141592653589793,
    "rR": 0.6858, "mR": 8.5, "IRxx": 0.095625, "IRyy": 0.19125,
    "xB": 0.4, "zB": -0.6, "mB": 95.0, "IBxx": 9.2, "IByy": 11.0, "IBzz": 2.8, "IBxz": 2.4,
    "xH": 0.9, "zH": -0.66, "mH": 1.5, "IHxx": 0.05892, "IHyy": 0.06, "IHzz": 0.00708,
    "IHxz": -0.00756,
    "rF": 0.6858, "mF": 1.84, "IFxx": 0.096, "IFyy": 0.195,
}
"""Table 3.5: the Whipple parameters of the steer-by-wire bicycle as printed (SI units,
Meijaard 2007 names; ``lam`` = pi/10 rad). ``IFyy = 0.195`` breaks the triangle inequality of a
wheel (:func:`bikeopt.model.parameters.steer_by_wire_table35` says what it uses instead)."""

TABLE_3_6 = {
    "haptics-on": {
        "M": ((129.560969317222, 1.90339264112109), (1.90339264112109, 0.153300561290599)),
        "C1": ((0.0, 37.686356977648515), (-0.540721349837341, 1.003016812829302)),
        "K0": ((-104.1937454016045, -1.7093813017294), (-1.7093813017294, -0.4997649614618)),
        "K2": ((0.0, 97.758506542423220), (0.0, 1.724635288121681)),
        "c_s": 0.014408, "l_g": 0.84,
    },
    "haptics-off": {
        "M": ((129.560969317222, 1.90339264112109), (0.0, 0.096)),
        "C1": ((0.0, 37.686356977648515), (0.0, 0.0)),
        "K0": ((-104.1937454016045, -1.7093813017294), (0.0, 0.0)),
        "K2": ((0.0, 97.758506542423220), (0.0, 0.0)),
        "c_s": 0.0, "l_g": 0.84,
    },
}
"""Table 3.6: canonical matrices of eq. 3.1 (``K0`` without ``g``) of the steer-by-wire
bicycle, haptics on and off (eq. 3.4: the decoupled handlebar), with the disturbance's steer
(``c_s`` [m]) and roll (``l_g`` [m]) arms of eq. 3.9."""

LATERAL_TABLES = {"3.2": TABLE_3_2, "3.3": TABLE_3_3, "3.4": TABLE_3_4}
"""The chapter-3 gain tables by number: zero delay, variable delay, VDROP."""

TABLE_MODELS = {"3.2": "zero-delay", "3.3": "variable-delay", "3.4": "vdrop"}
"""The rider model of each chapter-3 gain table."""


def published_speeds(table: str, condition: str = "haptics-on") -> tuple:
    """Speeds [m/s] at which a chapter-3 table prints gains for a condition (none if unknown).

    Parameters
    ----------
    table : str
        ``3.2``, ``3.3``, ``3.4`` or ``D.1``.
    condition : str

    Returns
    -------
    tuple of float
    """
    if table == "D.1":
        return tuple(sorted(TABLE_D_1)) if condition == "haptics-on" else ()
    return tuple(sorted(LATERAL_TABLES.get(table, {}).get(condition, {})))


def lateral_gains(table: str, condition: str, speed: float) -> dict:
    """Published gains of a chapter-3 table (``3.2``, ``3.3``, ``3.4`` or ``D.1``).

    Parameters
    ----------
    table : str
    condition : str
        One of :data:`MODEL_CONDITIONS` (D.1 has only ``haptics-on``).
    speed : float
        2.8, 3.6, 4.7 or 5.7 [m/s].

    Returns
    -------
    dict
        Gain name -> value, in :data:`LATERAL_GAINS` order; gains printed as "-" left out.

    Raises
    ------
    BikeoptInputError
        For a table, condition or speed the thesis does not print.
    """
    where = f"thesis Table {table}"
    if table == "D.1":
        if condition != "haptics-on":
            raise BikeoptInputError("condition", condition, "haptics-on (Table D.1 has only "
                                    "that condition)", where)
        speeds = TABLE_D_1
    elif table in LATERAL_TABLES:
        if condition not in LATERAL_TABLES[table]:
            raise BikeoptInputError("condition", condition,
                                    f"one of {sorted(LATERAL_TABLES[table])}", where)
        speeds = LATERAL_TABLES[table][condition]
    else:
        raise BikeoptInputError("table", table, f"one of {sorted(LATERAL_TABLES)} or 'D.1'")
    if speed not in speeds:
        raise BikeoptInputError("speed", speed, f"a speed of the table: {sorted(speeds)} m/s",
                                where)
    values = speeds[speed]["value"]
    return {g: values[g] for g in LATERAL_GAINS if values.get(g) is not None}


def table_4_1(speed: float, statistic: str = "mean") -> dict:
    """Table 4.1's mean (or standard deviation) of each cocontraction gain at ``speed``.

    Parameters
    ----------
    speed : float
        2.68, 3.68, 4.49 or 5.63 [m/s].
    statistic : {"mean", "sd"}

    Returns
    -------
    dict
        Gain name -> value, in :data:`STEERING_GAINS` order.
    """
    column = {"mean": 0, "sd": 1}[statistic]
    return {g: pair[column] for g, pair in zip(STEERING_GAINS, TABLE_4_1[speed], strict=True)}
