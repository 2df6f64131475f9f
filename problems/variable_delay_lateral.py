"""Variable delay rider model under lateral perturbations (thesis 3.3.2, Table 3.3).

Every sensory channel is delayed (vestibular 50 ms, muscle spindles and Golgi tendon organs
25 ms, vision 200 ms) without compensation; same data, cost and conditions as Table 3.2.
"""

from bikeopt.estimation.problem import lateral

# With 200 ms visual delays only moderate gains stabilise the loop, and smaller ones still
# without torque feedback or with the haptics-off plant (Table 3.3); starts are drawn from
# these boxes (gain: lower, upper) so that enough of them are stable.
START_BOXES = {
    "haptics-on": {"K_phidot": (-80, 0), "K_deltadot": (0, 5), "K_phi": (-160, 0),
                   "K_delta": (0, 30), "K_psi": (-70, 0), "K_Tdelta": (0, 5)},
    "no-torque-feedback": {"K_phidot": (-30, 0), "K_deltadot": (0, 5), "K_phi": (-40, 0),
                           "K_delta": (0, 10), "K_psi": (-20, 0)},
    "haptics-off": {"K_phidot": (-30, 0), "K_deltadot": (0, 5), "K_phi": (-80, 0),
                    "K_delta": (0, 25), "K_psi": (-15, 0), "K_Tdelta": (0, 5)},
}

GRID = {"condition": ["haptics-on", "no-torque-feedback", "haptics-off"],
        "speed": [2.8, 3.6, 4.7, 5.7]}


def problem(condition="haptics-on", speed=2.8, starts=16, seed=0):
    return lateral("variable-delay", condition, speed, starts=starts, seed=seed,
                   start_box=tuple((g, *box) for g, box in START_BOXES[condition].items()))
