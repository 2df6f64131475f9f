"""Cocontraction model under steering perturbations (thesis chapter 4, Table 4.1, Figs. 4.7-4.8).

Five delayed reflexive gains and two undelayed intrinsic gains (steer stiffness and damping by
cocontraction) fitted to every rider of the steering dataset individually, at the four speeds,
by eq. 4.1 (roll 0.8, steer 0.16, torque effort 0.04).
"""

from bikeopt.estimation.problem import steering

RIDERS = [f"rider{i:02d}" for i in range(1, 15)]
GRID = {"rider": RIDERS, "speed": [2.68, 3.68, 4.49, 5.63]}


def problem(rider="rider01", speed=2.68, starts=8, seed=0):
    return steering(rider, speed, starts=starts, seed=seed)
