"""Zero delay rider model under lateral perturbations (thesis section 3.3.1, Table 3.2).

C. Christoforidis, *Rider control identification in cycling taking into account steer torque
feedback and sensorial delays*, MSc thesis, chapter 3.

Plant (3.2.1)
    The steer-by-wire Whipple-Carvallo bicycle of Table 3.6 with heading (eq. 3.3) and the
    lateral force at the seat post (eq. 3.9); haptics off: eq. 3.4. Neuromuscular filter of
    eq. 3.10-3.11 (``omega_c = 2 pi 2.17`` rad/s, ``zeta = 1/sqrt(2)``), zero-order hold at 5 ms.
Rider (3.2.2)
    ``a = -K y`` with ``y = [phi', delta', phi, delta, psi, T_delta]`` sensed without delay.
Conditions (3.2 step 5)
    Haptics on with torque feedback; without it (``K_Tdelta = 0``); haptics off.
Data (3.2 steps 1-4)
    The training subset's median rider: its IRFs convolved with its haptics-on runs'
    disturbance.
Objective (eq. 3.12)
    Steer fit 0.8, heading fit 0.16 (scales 0.4 rad), torque effort 0.04 (scale 10 N m).
Bounds (3.2.3)
    ``K_delta, K_deltadot >= 0``; ``K_phi, K_psi`` in [-250, 250].
Solve
    IPOPT from 16 seeded stable starts, exact gradient and Hessian.
Comparison
    Thesis Table 3.2 (``bikeopt.thesis.TABLE_3_2``).
"""

from bikeopt.estimation import FitSettings
from bikeopt.model.riders import zero_delay
from bikeopt.thesis.conditions import MODEL_CONDITIONS, lateral_problem

GRID = {"condition": list(MODEL_CONDITIONS), "speed": [2.8, 3.6, 4.7, 5.7]}
SETTINGS = FitSettings(starts=16, seed=0)


def problem(condition="haptics-on", speed=2.8):
    """The zero-delay fit of one condition and speed (Table 3.2)."""
    return lateral_problem(zero_delay(), condition, speed, table="3.2")


if __name__ == "__main__":
    from bikeopt.estimation import compare_published, fit

    print("\n".join(compare_published(fit(problem(), SETTINGS))))
