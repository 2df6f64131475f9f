"""VDROP rider model under lateral perturbations (thesis 3.3.3, Table 3.4).

The gains of the variable delay reafferent optimal predictor model are fitted to the
non-parametric outputs of the training set's median rider (haptics-on data), by minimizing
eq. 3.12 (steer 0.8, heading 0.16, torque effort 0.04; scales 0.4 rad, 0.4 rad, 10 N m), in
three conditions: haptics on with torque feedback, haptics on without it (K_Tdelta = 0), and the
haptics-off plant with the internal model left haptics on. One fit per condition and speed.
"""

from bikeopt.estimation.problem import lateral

GRID = {"condition": ["haptics-on", "no-torque-feedback", "haptics-off"],
        "speed": [2.8, 3.6, 4.7, 5.7]}


def problem(condition="haptics-on", speed=2.8, starts=16, seed=0):
    return lateral("vdrop", condition, speed, starts=starts, seed=seed)
