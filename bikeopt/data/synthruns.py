"""Drawing synthetic riders and simulating their runs, every random number from a seed stream.

Randomness comes only from ``numpy.random.SeedSequence(seed, spawn_key=(stream, ...))`` with one
stream per purpose (split, rider gains, pulses, remnant, sensor noise) and per rider/run, so a run
does not change when other riders are added and the result does not depend on ``workers``.

- :func:`split_riders`: the seeded train/validation split (half and half, thesis 3.2 step 3).
- :func:`draw_rider`: a rider's gains around its model's table
  (:mod:`bikeopt.data.population`), accepted only if every gain is inside its bound and every
  run's closed loop is stable with margin (spectral radius <= ``max_spectral_radius``), redrawn
  from the rider's own stream otherwise; :class:`UnstableGainsError` when no draw is accepted.
- :func:`simulate_run`: seeded pulses (:mod:`bikeopt.data.pulses`) and a remnant on the neural
  command on the 5 ms grid, the closed loop at 5 ms, the record at the recording rate
  reconstructed exactly between the steps (:mod:`bikeopt.data.recording`), the unmodelled upper
  body where set (:mod:`bikeopt.data.upperbody`), white sensor noise on every measured column.
"""

from __future__ import annotations

import numpy as np
from scipy import signal

from bikeopt.data import population, pulses, recording, riderstructure
from bikeopt.data.format import SIGNALS, SUBSETS
from bikeopt.data.synthsettings import SynthSettings
from bikeopt.data.upperbody import relative_roll
from bikeopt.errors import BikeoptInputError

(_STREAM_SPLIT, _STREAM_RIDER, _STREAM_PULSES, _STREAM_REMNANT, _STREAM_SENSOR,
 _STREAM_STRUCTURE) = range(6)


class UnstableGainsError(BikeoptInputError):
    """No draw of a rider's gains gives every run a stable closed loop within its bounds.

    Parameters
    ----------
    field, value, expected, where
        As :class:`~bikeopt.errors.BikeoptInputError`; ``expected`` lists the runs.
    runs : tuple of str
        The runs whose loops rejected the draws.
    """

    def __init__(self, field, value, expected, where=None, runs=()):
        super().__init__(field, value, expected, where)
        self.runs = tuple(runs)

    def __reduce__(self):
        return type(self), (self.field, self.value, self.expected, self.where, self.runs)


def rider_name(index: int) -> str:
    """The name of rider ``index`` (from 0): ``rider01``, ``rider02``, ...

    Parameters
    ----------
    index : int

    Returns
    -------
    str
    """
    return f"rider{index + 1:02d}"


def run_id(rider: str, speed: float, condition: str) -> str:
    """The id of a rider's run at a speed and condition, e.g. ``rider01_v2.8_haptics-on``.

    Parameters
    ----------
    rider : str
    speed : float
        [m/s].
    condition : str

    Returns
    -------
    str
    """
    return f"{rider}_v{speed:g}_{condition}"


def _rng(settings: SynthSettings, *key: int) -> np.random.Generator:
    return np.random.default_rng(np.random.SeedSequence(settings.seed, spawn_key=key))


def split_riders(settings: SynthSettings) -> dict[str, str]:
    """Seeded train/validation split: rider -> subset (train gets the odd one out).

    Parameters
    ----------
    settings : SynthSettings

    Returns
    -------
    dict of str -> str
        In rider order.
    """
    order = _rng(settings, _STREAM_SPLIT).permutation(settings.riders)
    n_train = settings.riders - settings.riders // 2
    subset = {}
    for position, index in enumerate(order):
        subset[rider_name(int(index))] = SUBSETS[0] if position < n_train else SUBSETS[1]
    return {rider_name(i): subset[rider_name(i)] for i in range(settings.riders)}


def _proposal(settings: SynthSettings, z: np.ndarray) -> dict:
    if settings.kind == "lateral":
        return population.lateral_proposal(z, settings.spread, settings.conditions,
                                           settings.speeds,
                                           population.MODEL_TABLES[settings.model])
    return population.steering_proposal(z, settings.spread, settings.speeds)


def _table(settings: SynthSettings) -> str:
    return (f"thesis Table {population.MODEL_TABLES[settings.model]}" if settings.kind ==
            "lateral" else "thesis Table 4.1")


def draw_rider(settings: SynthSettings, index: int):
    """Gains of rider ``index`` for every run, with the closed loops that accepted them.

    Parameters
    ----------
    settings : SynthSettings
    index : int
        Rider index (from 0).

    Returns
    -------
    gains : dict
        ``(condition, speed) -> {gain: value}``.
    loops : dict
        ``(condition, speed) -> recording.Loop``.
    z : ndarray
        The accepted standard normals.
    attempts : int
        Draws made.
    structure : dict or None
        The drawn delays and neuromuscular parameters by name
        (:mod:`bikeopt.data.riderstructure`), None with the thesis's structure.

    Raises
    ------
    UnstableGainsError
        If no draw within ``max_attempts`` is accepted (at ``spread = 0`` after the first: every
        draw is the table's gains), naming the runs that rejected them.
    """
    rng = _rng(settings, _STREAM_RIDER, index)
    names = population.LATERAL_GAINS if settings.kind == "lateral" else population.STEERING_GAINS
    rider = recording.rider_model(settings.kind, settings.model, settings.delay_scale)
    nm, structure = None, None
    if settings.structure == "drawn":
        rider, nm, structure = riderstructure.draw(_rng(settings, _STREAM_STRUCTURE, index), rider)
    # At spread 0 every draw is the table's gains: one draw decides, and every run is checked
    # so that the error can list all the unstable ones.
    exhaustive = settings.spread == 0
    attempts = settings.max_attempts if not exhaustive else 1
    rejected = {}  # (condition, speed) -> {"bound": draws, "unstable": draws}
    for attempt in range(1, attempts + 1):
        z = rng.standard_normal(len(names))
        proposal = _proposal(settings, z)
        outside = [key for key, g in proposal.items() if not population.within_bounds(g)]
        for key in outside:
            _count(rejected, key, "bound")
        if outside:
            continue
        loops, stable = {}, True
        # haptics-off loops (general form) reject most proposals: try them first
        for (cond, v), g in sorted(proposal.items(), key=lambda item: item[0][0] != "haptics-off"):
            loop = recording.make_loop(settings.kind, cond, v, g, neuromuscular=nm, rider=rider)
            if loop.spectral_radius > settings.max_spectral_radius:
                _count(rejected, (cond, v), "unstable", loop.spectral_radius)
                stable = False
                if not exhaustive:
                    break
            loops[cond, v] = loop
        if stable:
            return proposal, loops, z, attempt, structure
    raise _unstable(settings, index, rider, rejected, attempts)


def _count(rejected: dict, key: tuple, reason: str, radius: float | None = None) -> None:
    entry = rejected.setdefault(key, {"bound": 0, "unstable": 0, "radius": None})
    entry[reason] += 1
    if radius is not None:
        entry["radius"] = radius


def _unstable(settings, index, rider, rejected, attempts) -> UnstableGainsError:
    """The error of a rider without an accepted draw: each rejecting run, why, and its
    spectral radius at the table's own gains (spread 0)."""
    name = rider_name(index)
    median = _proposal(settings, np.zeros(len(rider.gain_names)))
    runs, parts = [], []
    order = sorted(rejected.items(), key=lambda item: -(item[1]["bound"] + item[1]["unstable"]))
    for (cond, v), entry in order:
        rid = run_id(name, v, cond)
        runs.append(rid)
        why = []
        if entry["unstable"]:
            why.append(f"unstable in {entry['unstable']} of {attempts} draws")
        if entry["bound"]:
            why.append(f"a gain outside its bound in {entry['bound']} of {attempts} draws")
        g = median[cond, v]
        if attempts == 1 and entry["radius"] is not None:
            at_table = f"spectral radius {entry['radius']:.5f}"
        elif not population.within_bounds(g):
            at_table = "a gain outside its bound"
        else:
            radius = recording.make_loop(settings.kind, cond, v, g, rider=rider).spectral_radius
            at_table = f"spectral radius {radius:.5f}"
        parts.append(f"{rid} ({', '.join(why)}; at the table's gains: {at_table})")
    expected = (f"gains of {_table(settings)} ({settings.model} model) whose closed loop is "
                f"stable with margin (spectral radius <= {settings.max_spectral_radius:g}) and "
                f"within the bounds in every run; rejected by {'; '.join(parts)}")
    if settings.spread > 0:
        return UnstableGainsError(
            "spread", settings.spread, f"a spread at which rider {name} gets stable gains "
            f"within {attempts} draws: {expected}", "synthetic generator", runs)
    return UnstableGainsError("model", settings.model, expected, "synthetic generator", runs)


def remnant(settings: SynthSettings, key: tuple, n_steps: int) -> np.ndarray:
    """The remnant of a run on the 5 ms grid [N m], shape (n_steps,).

    White, or a stationary first-order low-pass (Ornstein-Uhlenbeck) process with corner
    ``remnant_cutoff``: ``r_k = alpha r_(k-1) + sqrt(1 - alpha^2) e_k``, ``alpha =
    exp(-2 pi f_c dt)``, ``r_0 = e_0``; either way with standard deviation ``remnant_std``.

    Parameters
    ----------
    settings : SynthSettings
    key : tuple of int
        The run's seed key ``(rider, speed index, condition index)``.
    n_steps : int

    Returns
    -------
    ndarray
    """
    e = _rng(settings, _STREAM_REMNANT, *key).standard_normal(n_steps)
    if settings.remnant_cutoff == 0:
        return settings.remnant_std * e
    alpha = np.exp(-2.0 * np.pi * settings.remnant_cutoff * recording.DT)
    b = np.sqrt(1.0 - alpha * alpha)
    coloured = signal.lfilter([b], [1.0, -alpha], e, zi=[e[0] * (1.0 - b)])[0]
    return settings.remnant_std * coloured


def simulate_run(settings: SynthSettings, loop: recording.Loop, key: tuple, speed: float,
                 condition: str):
    """Simulate one run.

    Parameters
    ----------
    settings : SynthSettings
    loop : recording.Loop
        The run's closed loop at the rider's gains (:func:`draw_rider`).
    key : tuple of int
        ``(rider, speed index, condition index)``: the run's seed streams.
    speed : float
        [m/s].
    condition : str

    Returns
    -------
    measured : dict of str -> ndarray, shape (N,)
        Every column of :data:`~bikeopt.data.format.SIGNALS` at the recording rate.
    truth : dict of str -> ndarray, shape (N_5ms,)
        Noise-free signals on the 5 ms grid (``phi_ub``, ``phidot_ub`` too with an upper body).
    facts : dict
        Gains, spectral radius, pulses, peak angles and seed key, for truth.json.
    """
    n_steps = int(round(settings.duration / recording.DT))
    up = settings.up
    drawn = pulses.draw_pulses(_rng(settings, _STREAM_PULSES, *key), settings.pulses,
                               settings.duration)
    w = pulses.pulse_train(drawn, settings.pulses, n_steps, recording.DT)
    r = remnant(settings, key, n_steps)
    x, out = recording.run_loop(loop, w, r)
    steering = settings.kind == "steering"
    A, G, _ = recording.recording_plant(settings.kind, condition, speed)
    u = np.column_stack([out["a"], out["T_int"], w] if steering else [out["a"], w])
    if steering:
        psi = recording.heading_on_grid(A, G, x, u, recording.DT)
        x = np.column_stack([x, psi])
        out["psi"] = psi
    fine = recording.fine_states(A, G, x, u, recording.DT, up)
    torque = fine[:, 4] + np.repeat(out["T_int"], up) if steering else fine[:, 5]
    clean = {"w": np.repeat(w, up), "phidot": fine[:, 0], "deltadot": fine[:, 1],
             "phi": fine[:, 2], "delta": fine[:, 3], "psi": fine[:, -1 if steering else 4],
             "T_delta": torque, "speed": np.full(n_steps * up, float(speed))}
    hinge = None
    if settings.upper_body is not None:
        hinge = relative_roll(settings.upper_body, w, recording.DT)
        Au, Gu = settings.upper_body.system()
        hinge_fine = recording.fine_states(Au, Gu, hinge, w[:, None], recording.DT, up)
        clean["phi"] = clean["phi"] + hinge_fine[:, 0]
        clean["phidot"] = clean["phidot"] + hinge_fine[:, 1]
    std = dict(settings.sensor_std)
    noise = _rng(settings, _STREAM_SENSOR, *key).standard_normal((len(SIGNALS), n_steps * up))
    measured = {name: clean[name] + std[name] * noise[i] for i, name in enumerate(SIGNALS)}
    # The 5 ms grid as every up-th recorded time, so the truth's times equal the record's.
    truth = {"time": np.arange(n_steps) * up / settings.sample_rate, "w": w, "remnant": r}
    truth.update({name: out[name] for name in ("phidot", "deltadot", "phi", "delta", "psi",
                                               "T_delta", "a")})
    if steering:
        truth.update(T_ref=out["T_ref"], T_int=out["T_int"])
    if hinge is not None:
        truth.update(phi_ub=hinge[:, 0], phidot_ub=hinge[:, 1])
    # Eigenvalues differ in the last digits with the BLAS thread count (workers run with one
    # thread), so the truth records 6 significant digits: the same bytes whatever ``workers``.
    facts = {"gains": loop.gains, "spectral_radius": float(f"{loop.spectral_radius:.6g}"),
             "pulses": [[p.onset, p.duration, p.peak] for p in drawn],
             "max_abs_phi": float(np.max(np.abs(out["phi"]))),
             "max_abs_delta": float(np.max(np.abs(out["delta"]))),
             "seed_key": list(key)}
    return measured, truth, facts
