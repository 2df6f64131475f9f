"""Variable delay rider model under lateral perturbations (thesis section 3.3.2, Table 3.3).

C. Christoforidis, *Rider control identification in cycling taking into account steer torque
feedback and sensorial delays*, MSc thesis, chapter 3.

Plant (3.2.1)
    As Table 3.2: the steer-by-wire bicycle of Table 3.6 (eq. 3.4 for haptics off), heading,
    lateral force at the seat post, neuromuscular filter of eq. 3.10-3.11, 5 ms zero-order hold.
Rider (3.2.2)
    ``a = -K m`` where every sensed channel is delayed without compensation: ``phi'`` 50 ms
    (vestibular), ``delta'``, ``delta`` and ``T_delta`` 25 ms (muscle spindles, Golgi tendon
    organs), ``phi`` and ``psi`` 200 ms (vision).
Conditions, data, objective, bounds
    As Table 3.2 (eq. 3.12 on the training subset's median rider, bounds of 3.2.3).
Starts (not in the thesis)
    With 200 ms visual delays only moderate gains stabilise the loop, and smaller ones still
    without torque feedback or with the haptics-off plant (Table 3.3 reports them); the starts
    are drawn from the boxes below so that enough of them are stable.
Solve
    IPOPT from 16 seeded stable starts, exact gradient and Hessian.
Comparison
    Thesis Table 3.3 (``bikeopt.thesis.TABLE_3_3``).
"""

from bikeopt.estimation import FitSettings
from bikeopt.model.riders import variable_delay
from bikeopt.thesis.conditions import MODEL_CONDITIONS, lateral_problem

START_BOXES = {
    "haptics-on": {"K_phidot": (-80, 0), "K_deltadot": (0, 5), "K_phi": (-160, 0),
                   "K_delta": (0, 30), "K_psi": (-70, 0), "K_Tdelta": (0, 5)},
    "no-torque-feedback": {"K_phidot": (-30, 0), "K_deltadot": (0, 5), "K_phi": (-40, 0),
                           "K_delta": (0, 10), "K_psi": (-20, 0)},
    "haptics-off": {"K_phidot": (-30, 0), "K_deltadot": (0, 5), "K_phi": (-80, 0),
                    "K_delta": (0, 25), "K_psi": (-15, 0), "K_Tdelta": (0, 5)},
}
"""Start boxes (gain: low, high) per condition."""

GRID = {"condition": list(MODEL_CONDITIONS), "speed": [2.8, 3.6, 4.7, 5.7]}
SETTINGS = FitSettings(starts=16, seed=0)


def problem(condition="haptics-on", speed=2.8):
    """The variable-delay fit of one condition and speed (Table 3.3)."""
    base = lateral_problem(variable_delay(), condition, speed, table="3.3")
    return base.with_changes(rider=base.rider.with_start_box(**START_BOXES[condition]))


if __name__ == "__main__":
    from bikeopt.estimation import compare_published, fit

    print("\n".join(compare_published(fit(problem(), SETTINGS))))
