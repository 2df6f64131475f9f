"""VDROP without steer-rate feedback (thesis Appendix D, Table D.1).

C. Christoforidis, *Rider control identification in cycling taking into account steer torque
feedback and sensorial delays*, MSc thesis, 3.4 and Appendix D.

The VDROP problem of Table 3.4 (plant, predictor, data, eq. 3.12, bounds) in the haptics-on
condition with torque feedback, with the steer-rate pathway removed (``K_deltadot = 0``): the
thesis shows that the steer fit hardly changes (``VAF_delta`` drops by less than 1 %), so
reflexive steer damping adds little when torque feedback is present.

Solve: IPOPT from 16 seeded stable starts. Comparison: thesis Table D.1
(``bikeopt.thesis.TABLE_D_1``).
"""

from bikeopt.estimation import FitSettings
from bikeopt.model.riders import vdrop
from bikeopt.thesis.conditions import lateral_problem

GRID = {"speed": [2.8, 3.6, 4.7, 5.7]}
SETTINGS = FitSettings(starts=16, seed=0)


def problem(speed=2.8):
    """VDROP with ``K_deltadot = 0`` at one speed (Table D.1)."""
    base = lateral_problem(vdrop().fix(K_deltadot=0.0), "haptics-on", speed, table="D.1")
    return base.with_changes(name=f"vdrop-no-steer-rate/haptics-on/{speed:g}")


if __name__ == "__main__":
    from bikeopt.estimation import compare_published, fit

    print("\n".join(compare_published(fit(problem(), SETTINGS))))
