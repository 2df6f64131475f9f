"""The closed loop: stability with the thesis gains, predictor exactness, derivatives, forms."""

import numpy as np
import pytest

from bikeopt.errors import BikeoptInputError
from bikeopt.loop.closedloop import ClosedLoop
from bikeopt.loop.predictor import predict_literal
from bikeopt.loop.reference import simulate_reference
from bikeopt.model import bicycle, riders
from bikeopt.model.plant import discrete_plant
from bikeopt.thesis.published import lateral_gains, table_4_1


# Thesis Tables 3.2-3.4, haptics on with T_delta feedback, [K_phidot, K_deltadot, K_phi,
# K_delta, K_psi, K_Tdelta] per speed [m/s].
def _table(number, condition="haptics-on"):
    """Published gains in canonical order per speed (bikeopt.thesis, thesis Tables 3.2-3.4)."""
    return {v: list(lateral_gains(number, condition, v).values()) for v in (2.8, 3.6, 4.7, 5.7)}


TABLE_3_2, TABLE_3_3, TABLE_3_4 = _table("3.2"), _table("3.3"), _table("3.4")
TABLE_3_4_OFF_3_6 = _table("3.4", "haptics-off")[3.6]
TABLE_4_1 = {v: list(table_4_1(v).values()) for v in (2.68, 3.68, 4.49, 5.63)}
ON, OFF = bicycle.steer_by_wire("on"), bicycle.steer_by_wire("off")


@pytest.mark.parametrize("make, table", [(riders.zero_delay, TABLE_3_2),
                                         (riders.variable_delay, TABLE_3_3),
                                         (riders.vdrop, TABLE_3_4)],
                         ids=["zero-delay/3.2", "variable-delay/3.3", "vdrop/3.4"])
def test_thesis_gains_stabilise_their_model(make, table):
    for speed, gains in table.items():
        assert ClosedLoop(ON, speed, make()).spectral_radius(gains) < 1.0, speed


def test_vdrop_gains_without_predictor_are_unstable():
    # The variable-delay model cannot use the Table 3.4 gains: the predictor is what makes them
    # work (the acceptance of the closed-loop issue, thesis 3.3.3).
    rho = {v: ClosedLoop(ON, v, riders.variable_delay()).spectral_radius(g)
           for v, g in TABLE_3_4.items()}
    assert all(rho[v] > 1.0 for v in (3.6, 4.7, 5.7)), rho


def test_cocontraction_mean_gains_are_stable():
    for speed, gains in TABLE_4_1.items():
        loop = ClosedLoop(bicycle.steering_perturbation(), speed, riders.cocontraction())
        assert loop.spectral_radius(gains) < 1.0, speed


def test_unstable_loop_grows_in_simulation():
    # The spectral radius is consistent with what a simulation does.
    loop = ClosedLoop(ON, 5.7, riders.variable_delay())
    w = np.zeros(4000)
    w[10:30] = 50.0
    phi = loop.simulate(w, TABLE_3_4[5.7])["phi"]
    assert np.abs(phi[-500:]).max() > 100 * np.abs(phi[:500]).max()


@pytest.mark.parametrize("kind", ["vdrop", "dop"])
def test_perfect_predictor_is_exact_without_disturbance(kind):
    # With a perfect internal model and w = 0 the prediction equals the current sensed signals
    # after the first D steps, for any command history (docs/conventions.md, VDROP steps 1-3).
    rng = np.random.default_rng(7)
    p = discrete_plant(ON, 3.6)
    steps = riders.model(kind).delays.steps(0.005)
    D, n = max(steps), 160
    a = rng.normal(scale=5.0, size=n)
    x = np.zeros((n + 1, 7))
    for k in range(n):
        x[k + 1] = p.A @ x[k] + p.B[:, 0] * a[k]
    for k in range(D, n):
        pred = predict_literal(p.A, p.B[:, 0], steps, lambda i, lag, k=k: x[k - lag, i],
                               lambda lag, k=k: a[k - lag], x[k - D, 6])
        np.testing.assert_allclose(pred, x[k, :6], rtol=0, atol=1e-9 * np.abs(x).max())


def _central_difference(fun, K, i):
    """Central difference of ``fun`` with respect to gain ``i``."""
    h = 1e-4 * max(1.0, abs(K[i]))
    up, down = K.copy(), K.copy()
    up[i] += h
    down[i] -= h
    return (fun(up) - fun(down)) / (2 * h)


def _pulse(n, start=20, length=30, amplitude=80.0):
    w = np.zeros(n)
    w[start:start + length] = amplitude
    return w


CASES = {
    "zero-delay": (ON, riders.zero_delay(), TABLE_3_2[3.6]),
    "variable-delay": (ON, riders.variable_delay(), TABLE_3_3[3.6]),
    "vdrop-on": (ON, riders.vdrop(), TABLE_3_4[3.6]),
    "vdrop-off": (OFF, riders.vdrop(internal_model=ON), TABLE_3_4_OFF_3_6),
    "dop-on": (ON, riders.dop(), TABLE_3_2[3.6]),
    "dop-off": (OFF, riders.dop(internal_model=ON), TABLE_3_4_OFF_3_6),
    "cocontraction": (bicycle.steering_perturbation(), riders.cocontraction(), TABLE_4_1[3.68]),
}


@pytest.mark.parametrize("case", list(CASES))
def test_casadi_simulation_matches_literal_loop(case):
    bike, rider, gains = CASES[case]
    speed = 3.68 if rider.intrinsic else 3.6
    loop = ClosedLoop(bike, speed, rider)
    rng = np.random.default_rng(3)
    n = 500
    w = _pulse(n, amplitude=5.0 if rider.intrinsic else 80.0)
    remnant = rng.normal(scale=0.3, size=n)
    sim = loop.simulate(w, gains, remnant)
    fast = np.column_stack([sim[name] for name in loop.output_names])
    slow = simulate_reference(loop, w, gains, remnant)
    np.testing.assert_allclose(fast, slow, rtol=0, atol=1e-10 * np.abs(slow).max())


@pytest.mark.parametrize("case", ["zero-delay", "variable-delay", "vdrop-on", "vdrop-off",
                                  "cocontraction"])
def test_output_derivatives_match_finite_differences(case):
    bike, rider, gains = CASES[case]
    speed = 3.68 if rider.intrinsic else 3.6
    loop = ClosedLoop(bike, speed, rider)
    n = 300
    w = _pulse(n, amplitude=5.0 if rider.intrinsic else 80.0)
    _, jac = loop.derivatives(w, gains, order=1)
    K = np.array(gains, dtype=float)
    for i in range(K.size):
        fd = _central_difference(lambda k: simulate_reference(loop, w, k), K, i)
        scale = np.abs(fd).max()
        np.testing.assert_allclose(jac[:, :, i], fd, rtol=0, atol=1e-6 * scale,
                                   err_msg=rider.gain_names[i])


def test_second_derivatives_match_finite_differences_of_first():
    bike, rider, gains = CASES["vdrop-on"]
    loop = ClosedLoop(bike, 3.6, rider)
    w = _pulse(300)
    _, _, hess = loop.derivatives(w, gains, order=2)
    K = np.array(gains, dtype=float)
    for i in range(K.size):
        fd = _central_difference(lambda k: loop.derivatives(w, k)[1], K, i)
        np.testing.assert_allclose(hess[:, :, :, i], fd, rtol=0, atol=1e-6 * np.abs(fd).max())


def test_delay_free_form_equals_general_form():
    # A perfect internal model given explicitly (a renamed copy of the plant) forces the general
    # form with its 434-state delay lines; it must equal the 7-state exact form.
    copy = ON.with_changes(name="copy of the plant")
    exact = ClosedLoop(ON, 4.7, riders.vdrop())
    general = ClosedLoop(ON, 4.7, riders.vdrop(internal_model=copy))
    assert exact.layout.form == "delay-free" and general.layout.form == "general"
    w = _pulse(800)
    a, b = exact.simulate(w, TABLE_3_4[4.7]), general.simulate(w, TABLE_3_4[4.7])
    for name in exact.output_names:
        np.testing.assert_allclose(a[name], b[name], rtol=0, atol=1e-11 * np.abs(b[name]).max())
    assert exact.spectral_radius(TABLE_3_4[4.7]) == pytest.approx(
        general.spectral_radius(TABLE_3_4[4.7]), rel=1e-9)


def test_removed_pathway_is_a_fixed_gain():
    rider = riders.vdrop().without("K_Tdelta")
    assert rider.free_gains == ("K_phidot", "K_deltadot", "K_phi", "K_delta", "K_psi")
    loop = ClosedLoop(ON, 2.8, rider)
    gains = dict(zip(rider.free_gains, TABLE_3_4[2.8][:5], strict=True))
    full = dict(gains, K_Tdelta=0.0)
    w = _pulse(300)
    np.testing.assert_array_equal(loop.simulate(w, gains)["delta"],
                                  ClosedLoop(ON, 2.8, riders.vdrop()).simulate(w, full)["delta"])


def test_bad_gains_are_named():
    loop = ClosedLoop(ON, 3.6, riders.vdrop())
    with pytest.raises(BikeoptInputError, match="6 values in the order K_phidot"):
        loop.simulate(np.zeros(10), [1.0, 2.0])
    with pytest.raises(BikeoptInputError, match="gain = 'K_foo'"):
        loop.simulate(np.zeros(10), {"K_foo": 1.0})
    with pytest.raises(BikeoptInputError, match=r"w\[3\] = nan"):
        loop.simulate(np.array([0, 0, 0, np.nan]), TABLE_3_4[3.6])


def test_simulate_cli_writes_the_documented_csv(tmp_path, capsys):
    from bikeopt.cli.main import main

    out = tmp_path / "sim.csv"
    assert main(["simulate", "--model", "vdrop", "--speed", "2.8",
                 "--gains=-111.62,1.80,-248.74,45.60,-94.18,4.66", "--pulse", "100,0.2,0.5",
                 "--duration", "3", "--out", str(out)]) == 0
    data = np.genfromtxt(out, delimiter=",", names=True)
    assert data.dtype.names == ("time", "w", "phidot", "deltadot", "phi", "delta", "psi",
                                "T_delta")
    assert data.size == 600 and data["time"][1] == pytest.approx(0.005)
    # w_k = A for START <= k dt < START + DURATION: steps 100..139.
    assert np.flatnonzero(data["w"]).tolist() == list(range(100, 140))
    loop = ClosedLoop(ON, 2.8, riders.vdrop())
    ref = simulate_reference(loop, data["w"], TABLE_3_4[2.8])
    np.testing.assert_allclose(data["delta"], ref[:, 3], rtol=0, atol=1e-12)


@pytest.mark.parametrize("argv, message", [
    (["--model", "vdrop", "--gains=1,2"], "--gains"),
    (["--model", "bogus", "--gains=1,2,3,4,5,6"], "--model"),
    (["--model", "vdrop", "--gains=1,2,3,4,5,6", "--pulse", "1,2"], "--pulse"),
])
def test_simulate_cli_bad_arguments(argv, message, tmp_path, capsys):
    from bikeopt.cli.main import main

    base = ["simulate", "--speed", "3", "--duration", "1", "--out", str(tmp_path / "x.csv")]
    if "--pulse" not in argv:
        base += ["--pulse", "1,0.1,0"]
    try:
        code = main(base + argv)
    except SystemExit as exc:
        code = exc.code
    assert code == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and message in err


@pytest.mark.parametrize("case", ["zero-delay", "variable-delay", "vdrop-on", "vdrop-off",
                                  "cocontraction"])
def test_adjoint_gradient_matches_finite_differences(case):
    # Independent methods: the forward sensitivities (to rounding), and central differences of
    # a weighted least-squares cost computed from the literal loop (to their truncation error).
    bike, rider, gains = CASES[case]
    speed = 3.68 if rider.intrinsic else 3.6
    loop = ClosedLoop(bike, speed, rider)
    n = 300
    w = _pulse(n, amplitude=5.0 if rider.intrinsic else 80.0)
    K = np.array(gains, dtype=float)
    target = simulate_reference(loop, w, K * 1.1)
    weights = np.zeros(len(loop.output_names))
    weights[[2, 3, len(rider.channels) - 1]] = (1.0, 3.0, 0.01)

    def cost(k):
        e = simulate_reference(loop, w, k) - target
        return np.sum(weights * e * e)

    out = loop.run(loop.inputs(w), K)
    grad = loop.gradient(w, K, 2 * weights * (out - target), out=out)
    _, jac = loop.derivatives(w, K)
    forward = np.einsum("ko,koi->i", 2 * weights * (out - target), jac)
    np.testing.assert_allclose(grad, forward, rtol=1e-10, atol=1e-12 * np.abs(forward).max())
    fd = np.array([_central_difference(cost, K, i) for i in range(K.size)])
    np.testing.assert_allclose(grad, fd, rtol=1e-5, atol=1e-9 * np.abs(fd).max())


@pytest.mark.parametrize("n_steps", [250, 100, 37])
def test_virtual_machine_run_equals_the_compiled_one_to_the_last_state(n_steps):
    """Without a compiler the loop runs in CasADi's virtual machine in blocks of 100 steps; a
    run whose length is not a multiple of 100 must end in the same state (a zero-padded last
    block ran the state past the run's end)."""
    from bikeopt.loop.derivatives import runner

    plant, model, gains = CASES["vdrop-off"]
    loop = ClosedLoop(plant, 3.6, model)
    rng = np.random.default_rng(3)
    U = loop.inputs(rng.normal(0, 50, n_steps), rng.normal(0, 1, n_steps))
    K = loop.rider.gain_vector(gains)
    run = runner(loop.layout, 0)
    z0 = rng.normal(0, 1e-3, run.nz)
    z_vm, out_vm = run._run_vm(z0, U, K, loop.P)
    if run.is_compiled:
        z_c, out_c = run(z0, U, K, loop.P)
    else:  # the same steps one at a time
        z_c, outs = z0, []
        for u in U:
            z_c, o = run.step(z_c, u, K, loop.P)
            z_c, outs = np.asarray(z_c).ravel(), outs + [np.asarray(o).ravel()]
        out_c = np.array(outs)
    np.testing.assert_allclose(out_vm, out_c, rtol=1e-12, atol=1e-12)
    np.testing.assert_allclose(z_vm, z_c, rtol=1e-12, atol=1e-12)
