"""Cocontraction model under steering perturbations (thesis chapter 4, Table 4.1).

C. Christoforidis, *Rider control identification in cycling taking into account steer torque
feedback and sensorial delays*, MSc thesis, chapter 4.

Plant (4.1.2)
    The haptics-on steer-by-wire bicycle of Table 3.6 with the passive rider's arms on the
    handlebar (``M[1,1] += 0.21`` kg m^2), perturbed by a steer torque ``w`` [N m]
    (``l_g = 0``, ``c_s = 1``), without heading; neuromuscular filter of eq. 3.10-3.11.
Rider (4.1.2)
    Reflexive torque ``T_ref``: the neuromuscular filter driven by ``a = -K_ref m`` on the
    delayed ``[phi', delta', phi, delta, T_delta]`` (five gains, no predictor); intrinsic torque
    ``T_int = -(K_int_delta delta + K_int_deltadot delta')`` from cocontraction, undelayed and
    bypassing the filter; the steer torque is ``T_ref + T_int``.
Data (4.1.2)
    Each of the 14 riders' own IRFs convolved with the disturbance of its runs (one fit per
    rider and speed).
Objective (eq. 4.1)
    Roll fit 0.8, steer fit 0.16 (scales 0.4 rad), torque effort 0.04 (scale 10 N m).
Bounds
    Spindle gains ``K_delta, K_deltadot >= 0``; intrinsic stiffness and damping ``>= 0``.
Solve
    IPOPT from 8 seeded stable starts per fit, exact gradient and Hessian.
Comparison
    Thesis Table 4.1: means and standard deviations over the riders
    (``bikeopt.thesis.TABLE_4_1``).
"""

from bikeopt.estimation import FitSettings
from bikeopt.model.riders import cocontraction
from bikeopt.thesis.conditions import steering_problem

RIDERS = [f"rider{i:02d}" for i in range(1, 15)]
GRID = {"rider": RIDERS, "speed": [2.68, 3.68, 4.49, 5.63]}
SETTINGS = FitSettings(starts=8, seed=0)


def problem(rider="rider01", speed=2.68):
    """The cocontraction fit of one rider and speed."""
    return steering_problem(cocontraction(), rider, speed)


if __name__ == "__main__":
    from bikeopt.estimation import compare_published, fit

    print("\n".join(compare_published(fit(problem(), SETTINGS))))
