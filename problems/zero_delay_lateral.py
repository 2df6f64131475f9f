"""Zero delay rider model under lateral perturbations (thesis 3.3.1, Table 3.2).

Six gains on undelayed signals, fitted to the training set's median rider by eq. 3.12, in the
three conditions of 3.2.3 at the four speeds.
"""

from bikeopt.estimation.problem import lateral

GRID = {"condition": ["haptics-on", "no-torque-feedback", "haptics-off"],
        "speed": [2.8, 3.6, 4.7, 5.7]}


def problem(condition="haptics-on", speed=2.8, starts=16, seed=0):
    return lateral("zero-delay", condition, speed, starts=starts, seed=seed)
