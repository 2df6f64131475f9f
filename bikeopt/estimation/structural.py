"""The gray-box cost with delays and neuromuscular parameters estimated with the gains.

:class:`StructuralCost` is :class:`~bikeopt.estimation.cost.GrayBoxCost` whose decision
variables are the free gains followed by the rider model's ``structure``
(:mod:`bikeopt.model.structure`): per sensory modality a delay [s], and ``omega_c`` [rad/s] and
``zeta`` [-]. At every point it builds the loop at those values (fractional delays
interpolated, the exact ZOH at that filter) and differentiates it exactly
(:mod:`bikeopt.loop.extended`): the gradient from one adjoint pass plus the injections, the
Hessian from one loop run per parameter. With an empty structure a problem builds the plain
:class:`GrayBoxCost`, so gains-only fits are unchanged (docs/structure.md).
"""

from __future__ import annotations

from dataclasses import replace

import numpy as np

from bikeopt.errors import BikeoptInputError
from bikeopt.estimation.cost import GrayBoxCost
from bikeopt.loop.closedloop import ClosedLoop
from bikeopt.loop.extended import LoopDerivatives, LoopParameter
from bikeopt.model.delays import DelaySet
from bikeopt.model.neuromuscular import NeuromuscularParameters
from bikeopt.model.structure import FreeParameter

DELAY_SCALE = 0.025
"""Scale of a delay in the identifiability analysis [s]: with its threshold 0.1, a delay is
determined when its predicted standard deviation is at most 2.5 ms (a 95 % interval of about
+-5 ms)."""


class StructuralCost(GrayBoxCost):
    """``V_N`` as a function of the free gains, delays and neuromuscular parameters.

    IPOPT sees the variables scaled by their start boxes (:attr:`variable_scale`) and stops
    at :attr:`ipopt_defaults`: a delay's second derivative jumps at grid points (the cubic
    interpolation is once continuously differentiable across them), so near one the last
    Newton steps only refine the cost in its eleventh digit.

    Parameters
    ----------
    plant : BicycleModel
    speed : float
        [m/s].
    rider : RiderModel
        With a non-empty ``structure``; its delays and ``neuromuscular`` are the values of the
        parameters it does not free.
    neuromuscular : NeuromuscularParameters
    dt : float
        [s].
    runs : sequence of FitRun
    terms : sequence of CostTerm
    """

    def __init__(self, plant, speed, rider, neuromuscular, dt, runs, terms):
        if not rider.structure and not rider.held:
            raise BikeoptInputError("rider", rider.kind, "a model with free or held delays or "
                                    "neuromuscular parameters (else use GrayBoxCost)")
        if rider.predictor and rider.internal_model not in (None, plant):
            raise BikeoptInputError("internal model", rider.internal_model.name,
                                    "a perfect internal model for a fitted structure")
        self.plant, self.speed, self.dt = plant, float(speed), float(dt)
        self.rider, self.base_neuromuscular = rider, neuromuscular
        self.structure, self.held = tuple(rider.structure), tuple(rider.held)
        self.windows = {c: p.upper for p in self.structure if p.kind == "delay"
                        for c in p.channels}
        self.state_inputs = any(p.kind == "neuromuscular" for p in self.structure)
        self._loops: dict = {}
        super().__init__(self._entry(self.nominal_structure())[0], runs, terms,
                         rider.free_gains)
        self.n_gains = len(self.free)
        self.free = self.free + tuple(p.name for p in self.structure)
        self.parameters = tuple(
            [LoopParameter(g, "gain", (g,)) for g in rider.free_gains]
            + [LoopParameter(p.name, p.kind, p.channels if p.kind == "delay" else (p.name,))
               for p in self.structure])
        self._inputs = None  # the inputs depend on the delays: built with each loop

    ipopt_defaults = {"ipopt.tol": 1e-10, "ipopt.acceptable_tol": 1e-5,
                      "ipopt.acceptable_iter": 5, "ipopt.acceptable_obj_change_tol": 1e-10,
                      "ipopt.mu_init": 1e-8, "ipopt.max_iter": 500}
    """IPOPT options of a structural fit, under :attr:`FitSettings.ipopt`.

    The starts begin at the gains-only optimum (:func:`structure_starts`): the gains-only
    barrier of 1e-3, which outweighs ``V_N`` (about 1e-4), would centre the delays between
    their bounds and send them into other minima (3 of 4 starts of one rider ended at a cost
    2.8 times the best), so it starts at 1e-8. Where the data leave a direction nearly free
    (the filter-torque family of a rider with torque feedback, a delay without information)
    IPOPT crawls along it with a dual infeasibility of 1e-6 to 1e-5 while ``V_N`` changes by
    1e-11 per iteration; the acceptable stop (five iterations with the NLP error below 1e-5
    and ``V_N`` changing by less than 1e-10) ends there at the same delays (docs/structure.md)."""

    @property
    def variable_scale(self) -> np.ndarray:
        """Scale of every decision variable for IPOPT: the width of its start box."""
        return np.array([hi - lo for lo, hi in (self.start_box_of(n) for n in self.free)])

    def nominal_structure(self) -> np.ndarray:
        """The structure's values in the rider model and the problem's filter."""
        delays, nm = self.rider.delays.as_dict(), self.base_neuromuscular
        return np.array([delays[p.channels[0]] if p.kind == "delay" else getattr(nm, p.name)
                         for p in self.structure])

    def _entry(self, values):
        """``(loop, inputs per run)`` at the structure's ``values`` (a few kept)."""
        key = tuple(float(v) for v in values)
        if key not in self._loops:
            delays = self.rider.delays.as_dict()
            nm = {"omega_c": self.base_neuromuscular.omega_c,
                  "zeta": self.base_neuromuscular.zeta,
                  **{p.name: p.value for p in self.held if p.kind == "neuromuscular"}}
            for p, v in zip(self.structure, key, strict=True):
                v = min(max(v, p.lower), p.upper)  # IPOPT may step 1e-8 past a bound
                if p.kind == "delay":
                    delays.update({c: v for c in p.channels})
                else:
                    nm[p.name] = v
            rider = self.rider.with_delays(DelaySet.from_dict(delays, self.rider.channels))
            loop = ClosedLoop(self.plant, self.speed, rider,
                              neuromuscular=NeuromuscularParameters(**nm, source="fitted"),
                              dt=self.dt, windows=self.windows, state_inputs=self.state_inputs,
                              delay_groups=[p.channels for p in self.structure
                                            if p.kind == "delay"])
            runs = getattr(self, "runs", None)
            if len(self._loops) >= 4:
                self._loops.pop(next(iter(self._loops)))
            self._loops[key] = (loop, None if runs is None else [loop.inputs(r.w) for r in runs])
        loop, inputs = self._loops[key]
        if inputs is None and getattr(self, "runs", None) is not None:
            inputs = [loop.inputs(r.w) for r in self.runs]
            self._loops[key] = (loop, inputs)
        return loop, inputs

    def with_runs(self, runs, terms=None) -> StructuralCost:
        """The same cost on other runs (and terms).

        Parameters
        ----------
        runs : sequence of FitRun
        terms : sequence of CostTerm, optional
            Default this cost's.

        Returns
        -------
        StructuralCost
        """
        return self._carry(StructuralCost(self.plant, self.speed, self.rider,
                                          self.base_neuromuscular, self.dt, runs,
                                          self.terms if terms is None else terms))

    def held_values(self) -> np.ndarray:
        """The values the held parameters are held at (:attr:`held`), in their units."""
        delays = self.rider.delays.as_dict()
        return np.array([delays[p.channels[0]] if p.kind == "delay" else p.value
                         for p in self.held])

    def with_held_at(self, values: dict) -> StructuralCost:
        """This cost with held parameters held at other values (their ranges kept).

        Parameters
        ----------
        values : dict of str -> float
            Held parameter name -> value, in its unit (within its range).

        Returns
        -------
        StructuralCost
        """
        delays, held = self.rider.delays.as_dict(), []
        for p in self.held:
            if p.name in values and p.kind == "delay":
                delays.update({c: float(values[p.name]) for c in p.channels})
            held.append(replace(p, value=float(values[p.name]))
                        if p.name in values and p.kind == "neuromuscular" else p)
        rider = replace(self.rider, delays=DelaySet.from_dict(delays, self.rider.channels),
                        held=tuple(held))
        return self._carry(StructuralCost(self.plant, self.speed, rider,
                                          self.base_neuromuscular, self.dt, self.runs,
                                          self.terms))

    def with_held_free(self) -> StructuralCost:
        """This cost with its held parameters freed after the others, bounded by their ranges.

        Its Hessian at ``[theta, held_values()]`` holds the cross-derivatives a held
        parameter's interval needs (:mod:`bikeopt.estimation.held`).

        Returns
        -------
        StructuralCost
        """
        freed = tuple(FreeParameter(p.name, p.kind, p.channels, p.lower, p.upper, p.lower,
                                    p.upper) for p in self.held)
        rider = replace(self.rider, structure=self.structure + freed, held=())
        # A freed filter parameter starts from the value it was held at.
        nm = replace(self.base_neuromuscular, **{p.name: p.value for p in self.held
                                                 if p.kind == "neuromuscular"})
        return self._carry(StructuralCost(self.plant, self.speed, rider, nm, self.dt, self.runs,
                                          self.terms))

    # -- the parameter vector -------------------------------------------------------------------
    def full_gains(self, theta) -> np.ndarray:
        """All gains of the model from ``theta`` (its first entries are the free gains).

        Parameters
        ----------
        theta : array_like, shape (p,)
            Free gains, then the structure's values, in the order of :attr:`free`.

        Returns
        -------
        ndarray, shape (n_gains,)
        """
        return super().full_gains(np.asarray(theta, dtype=float)[: self.n_gains])

    def loop_at(self, theta) -> ClosedLoop:
        """The loop at the structure's values in ``theta``.

        Parameters
        ----------
        theta : array_like, shape (p,)

        Returns
        -------
        ClosedLoop
        """
        return self._entry(np.asarray(theta, dtype=float)[self.n_gains:])[0]

    def bounds_of(self, name: str) -> tuple[float, float]:
        """Bounds of a gain or a structural parameter, in its unit.

        Parameters
        ----------
        name : str

        Returns
        -------
        tuple of (float, float)
        """
        p = self._structural(name)
        return (p.lower, p.upper) if p else super().bounds_of(name)

    def start_box_of(self, name: str) -> tuple[float, float]:
        """The start box of a gain or a structural parameter.

        Parameters
        ----------
        name : str

        Returns
        -------
        tuple of (float, float)
        """
        p = self._structural(name)
        return (p.start_low, p.start_high) if p else super().start_box_of(name)

    def _structural(self, name: str):
        return next((p for p in self.structure if p.name == name), None)

    def is_stable(self, theta) -> bool:
        """Whether the loop at ``theta`` (gains and structure) is stable.

        Parameters
        ----------
        theta : array_like, shape (p,)

        Returns
        -------
        bool
        """
        return self.loop_at(theta).is_stable(self.full_gains(theta))

    def units(self) -> dict:
        """Unit of every gain and structural parameter."""
        return self.rider.units()

    def scales(self, theta) -> np.ndarray:
        """Scales of the identifiability analysis: ``|theta|``, a delay :data:`DELAY_SCALE`.

        Parameters
        ----------
        theta : array_like, shape (p,)

        Returns
        -------
        ndarray, shape (p,)
        """
        s = super().scales(theta)
        for k, p in enumerate(self.structure):
            if p.kind == "delay":
                s[self.n_gains + k] = DELAY_SCALE
        return s

    # -- simulation and derivatives ------------------------------------------------------------
    def _simulate(self, theta):
        key = tuple(np.asarray(theta, dtype=float))
        if self._last is not None and self._last[0] == key:
            return self._last[1]
        loop, inputs = self._entry(np.asarray(theta, dtype=float)[self.n_gains:])
        self.loop = loop
        K = self.full_gains(theta)
        outs = [loop.run(U, K) for U in inputs]
        self._last = (key, outs)
        return outs

    def _parts(self, theta, hessian: bool):
        """Per run: ``(gradient, Hessian or None, sensitivities or None)`` at ``theta``.

        The last result is kept: IPOPT asks for the gradient and the Hessian at each iterate,
        and the Hessian's pass yields the gradient too."""
        key = tuple(np.asarray(theta, dtype=float))
        cached = getattr(self, "_last_parts", None)
        if cached is not None and cached[0] == key and (cached[1] or not hessian):
            return cached[2]
        parts = self._compute_parts(theta, hessian)
        self._last_parts = (key, hessian, parts)
        return parts

    def _compute_parts(self, theta, hessian: bool):
        outs = self._simulate(theta)
        K = self.full_gains(theta)
        derivs = LoopDerivatives(self.loop, self.parameters)
        parts = []
        for i, (run, out) in enumerate(zip(self.runs, outs, strict=True)):
            if self._diverged(out):
                return None
            d_out, curv = self._output_weights(i, out)
            parts.append(derivs.derivatives(out, run.w, K, d_out, curv if hessian else None))
        return parts

    def _gradient(self, theta) -> np.ndarray:
        # IPOPT asks for the gradient at an accepted iterate and then for the Hessian there:
        # one pass yields both.
        parts = self._parts(theta, hessian=True)
        if parts is None:
            return np.full(len(self.free), np.nan)
        return sum(g for g, _, _ in parts)

    def hessian(self, theta) -> np.ndarray:
        """Exact ``d2V_N/dtheta2`` over gains and structure: one run per parameter and data run.

        Parameters
        ----------
        theta : array_like, shape (p,)

        Returns
        -------
        ndarray, shape (p, p)
            NaN everywhere when the loop diverges.
        """
        self.evaluations["hessian"] += 1
        parts = self._parts(theta, hessian=True)
        n = len(self.free)
        if parts is None:
            return np.full((n, n), np.nan)
        return sum(H for _, H, _ in parts) + self._filtered_gauss_newton(theta)

    def _compute_sensitivities(self, theta) -> list[np.ndarray]:
        """Exact ``d yhat / d theta`` over gains and structure, per run (one run per parameter).

        Parameters
        ----------
        theta : array_like, shape (p,)

        Returns
        -------
        list of ndarray, shape (N, n_terms, p)
        """
        outs = self._simulate(theta)
        K = self.full_gains(theta)
        derivs = LoopDerivatives(self.loop, self.parameters)
        return [np.stack([derivs.sensitivity(derivs.injection(p, out, K, run.w), K)[:, self._col]
                          for p in self.parameters], axis=2)
                for run, out in zip(self.runs, outs, strict=True)]


def structure_starts(cost: StructuralCost, gains, n: int, seed: int, max_rounds: int = 50):
    """Starts of a structural fit: the best gains with the structure at nominal, then drawn.

    Parameters
    ----------
    cost : StructuralCost
    gains : array_like, shape (n_free_gains,)
        The best gains-only estimate at the nominal structure.
    n : int
        Starts wanted.
    seed : int
        Seed of the Latin hypercube over the structure's start box.
    max_rounds : int
        Hypercubes drawn at most for stable starts.

    Returns
    -------
    starts : ndarray, shape (n_found, p)
    rejected : int
        Drawn starts whose loop was unstable.
    """
    from scipy.stats import qmc

    gains = np.asarray(gains, dtype=float)
    starts = [np.concatenate([gains, cost.nominal_structure()])]
    lo = np.array([p.start_low for p in cost.structure])
    hi = np.array([p.start_high for p in cost.structure])
    sampler = qmc.LatinHypercube(d=len(lo), seed=np.random.default_rng(seed))
    rejected = 0
    for _ in range(max_rounds):
        if len(starts) >= n:
            break
        for z in qmc.scale(sampler.random(n), lo, hi):
            x = np.concatenate([gains, z])
            if len(starts) < n and np.isfinite(cost.value(x)) and cost.is_stable(x):
                starts.append(x)
            elif len(starts) < n:
                rejected += 1
    return np.array(starts[:n]), rejected
