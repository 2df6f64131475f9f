"""The thesis's identification problems, one file each (installed as ``bikeopt.problems``).

Each file states one method of the thesis as an identification problem: ``problem(**kw)``,
its ``GRID`` and ``SETTINGS`` (see :mod:`bikeopt.estimation.problemfile`). Run one with
``bikeopt run problems/vdrop_lateral.py``; ``bikeopt reproduce`` runs them all.
"""
