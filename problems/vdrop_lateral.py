"""VDROP rider model under lateral perturbations (thesis section 3.3.3, Table 3.4).

C. Christoforidis, *Rider control identification in cycling taking into account steer torque
feedback and sensorial delays*, MSc thesis, chapter 3. The method, in the thesis's order:

Plant (3.2.1)
    The Whipple-Carvallo bicycle ``M q'' + v C1 q' + (g K0 + v^2 K2) q = f``, ``q = [phi,
    delta]`` (eq. 3.1), with the steer-by-wire bicycle's matrices of Table 3.6, heading
    ``psi' = (v delta + c delta') cos(lambda) / w`` (eq. 3.3) and the lateral force ``w`` at the
    seat post entering as ``[l_g, c_s] w`` (eq. 3.9). Haptics off: the decoupled handlebar of
    eq. 3.4. Neuromuscular filter ``T'' = omega_c^2 (a - T) - 2 zeta omega_c T'`` with
    ``omega_c = 2 pi 2.17`` rad/s, ``zeta = 1/sqrt(2)`` (eq. 3.10-3.11); exact zero-order hold at
    5 ms (3.2.2).
Rider (3.2.2)
    ``a = -K s`` on ``s = [phi', delta', phi, delta, psi, T_delta]`` (six gains), each channel
    delayed (vestibular 50 ms, muscle spindles and Golgi tendon organs 25 ms, vision 200 ms) and
    compensated by the variable delay reafferent optimal predictor with the Smith correction
    (Figs. 3.7-3.8), whose internal model is the haptics-on bicycle.
Conditions (3.2 step 5)
    Haptics on with torque feedback; haptics on without it (``K_Tdelta = 0``); the haptics-off
    plant with the internal model left haptics on.
Data (3.2 steps 1-4)
    FIRs of every run (3.08 s, low-passed at 10 Hz); the median rider of the training subset;
    its IRFs convolved with the disturbance of each of its haptics-on runs at the speed.
Objective (eq. 3.12)
    ``V_N = 1/N sum_k [0.8 (delta_hat - delta)^2 / 0.4^2 + 0.16 (psi_hat - psi)^2 / 0.4^2 +
    0.04 T_delta_hat^2 / 10^2]``: two fit terms and a torque-effort term.
Bounds (3.2.3)
    ``K_delta, K_deltadot >= 0`` (muscle spindles); ``K_phi, K_psi`` in [-250, 250].
Solve
    bikeopt: IPOPT from 16 seeded stable starts with the exact gradient and Hessian (the thesis
    used a genetic algorithm, then gradient descent).
Comparison
    Thesis Table 3.4 (``bikeopt.thesis.TABLE_3_4``); ``python problems/vdrop_lateral.py`` fits
    one grid point and prints its estimates beside the table's.
"""

from bikeopt.estimation import FitSettings
from bikeopt.model.riders import vdrop
from bikeopt.thesis.conditions import MODEL_CONDITIONS, lateral_problem

GRID = {"condition": list(MODEL_CONDITIONS), "speed": [2.8, 3.6, 4.7, 5.7]}
SETTINGS = FitSettings(starts=16, seed=0)


def problem(condition="haptics-on", speed=2.8):
    """The VDROP fit of one condition and speed (Table 3.4)."""
    return lateral_problem(vdrop(), condition, speed, table="3.4")


if __name__ == "__main__":
    from bikeopt.estimation import compare_published, fit

    print("\n".join(compare_published(fit(problem(), SETTINGS))))
