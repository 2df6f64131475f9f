"""Variable delay rider model under lateral perturbations (thesis 3.3.2, Table 3.3).

Every sensory channel is delayed (vestibular 50 ms, muscle spindles and Golgi tendon organs
25 ms, vision 200 ms) without compensation; same data, cost and conditions as Table 3.2.
"""

from bikeopt.estimation.problem import lateral

GRID = {"condition": ["haptics-on", "no-torque-feedback", "haptics-off"],
        "speed": [2.8, 3.6, 4.7, 5.7]}


def problem(condition="haptics-on", speed=2.8, starts=16, seed=0):
    return lateral("variable-delay", condition, speed, starts=starts, seed=seed)
