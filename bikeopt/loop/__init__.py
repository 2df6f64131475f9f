"""The rider-bicycle closed loop: layouts, CasADi step maps, the predictor, exact derivatives.

>>> from bikeopt.loop import ClosedLoop                                  # doctest: +SKIP
>>> loop = ClosedLoop(steer_by_wire("on"), 3.6, vdrop())
>>> sim = loop.simulate(w, gains)

Modules: :mod:`~bikeopt.loop.layout` (the state and parameter vectors),
:mod:`~bikeopt.loop.stepmap` (the delay-free and general step maps),
:mod:`~bikeopt.loop.predictor` (VDROP and DOP), :mod:`~bikeopt.loop.derivatives` (forward
sensitivity and adjoint maps, and the routes the fits use), :mod:`~bikeopt.loop.compile`
(compiled maps), :mod:`~bikeopt.loop.closedloop` (:class:`ClosedLoop`),
:mod:`~bikeopt.loop.reference` (a literal NumPy loop for tests).
"""

from bikeopt.loop.closedloop import ClosedLoop, Simulation
from bikeopt.loop.layout import Layout
from bikeopt.loop.reference import simulate_reference

__all__ = ["ClosedLoop", "Layout", "Simulation", "simulate_reference"]
