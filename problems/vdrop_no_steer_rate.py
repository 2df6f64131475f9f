"""VDROP without steer-rate feedback (thesis Table D.1).

The VDROP model with torque feedback on the haptics-on bicycle, with the steer-rate pathway
removed (K_deltadot fixed at 0), to show that steering damping adds little to the fit.
"""

from bikeopt.estimation.problem import lateral

GRID = {"speed": [2.8, 3.6, 4.7, 5.7]}


def problem(speed=2.8, starts=16, seed=0):
    return lateral("vdrop", "haptics-on", speed, fixed=(("K_deltadot", 0.0),), starts=starts,
                   seed=seed)
