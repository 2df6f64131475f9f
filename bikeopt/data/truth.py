"""Ground truth of a synthetic dataset: the gains of every run and its noise-free signals.

``truth.json`` (parsed into ``Dataset.truth``) holds the generator settings, seed, noise levels,
model description, riders and, per run, ``gains``, ``pulses`` and ``spectral_radius``;
``truth/<run_id>.npy`` holds the run's noise-free signals on the 5 ms simulation grid
(``time, w, remnant, phidot, deltadot, phi, delta, psi, T_delta, a``; for steering also
``T_ref, T_int``; with an unmodelled upper body also ``phi_ub, phidot_ub``).
"""

from __future__ import annotations

import hashlib
import io

import numpy as np

from bikeopt.data.format import Dataset
from bikeopt.errors import BikeoptInputError


def _run_truth(dataset: Dataset, run_id: str, key: str):
    if not dataset.truth:
        raise BikeoptInputError("truth", None, "a dataset with ground truth (a synthetic one)",
                                str(dataset.path))
    table = dataset.truth.get(key, {})
    if run_id not in table:
        raise BikeoptInputError("run_id", run_id, "a run listed in the ground truth",
                                str(dataset.path))
    return table[run_id]


def truth_gains(dataset: Dataset, run_id: str) -> dict[str, float]:
    """The gains that generated run ``run_id``, in the rider model's canonical order.

    Parameters
    ----------
    dataset : Dataset
        A dataset with ground truth (a synthetic one).
    run_id : str
        A run listed in the ground truth.

    Returns
    -------
    dict of str -> float
        Gain name -> value, in the units of :data:`bikeopt.model.ridermodel.GAIN_UNITS`.

    Raises
    ------
    BikeoptInputError
        If the dataset has no ground truth or does not list the run.
    """
    gains = _run_truth(dataset, run_id, "runs")["gains"]
    order = dataset.truth["model"]["gain_names"]
    return {name: float(gains[name]) for name in order}


def truth_structure(dataset: Dataset, run_id: str) -> dict[str, float]:
    """The delays and neuromuscular parameters that generated run ``run_id``.

    Parameters
    ----------
    dataset : Dataset
        A dataset with ground truth.
    run_id : str
        A run listed in the ground truth.

    Returns
    -------
    dict of str -> float
        ``tau_<modality>`` [s], ``omega_c`` [rad/s], ``zeta`` [-]: the rider's drawn values
        (:mod:`bikeopt.data.riderstructure`), or with the thesis's structure its delays per
        modality and the model's neuromuscular filter.
    """
    from bikeopt.model.structure import delay_groups

    rider = _run_truth(dataset, run_id, "runs")["rider"]
    record = dataset.truth["riders"][rider]
    if "structure" in record:
        return {k: float(v) for k, v in record["structure"].items()}
    model = dataset.truth["model"]
    delays = model["delays"]
    out = {f"tau_{g}": float(delays[c[0]]) for g, c in delay_groups(list(delays)).items()
           if model["rider"] != "zero-delay"}
    out.update({k: float(v) for k, v in model["neuromuscular"].items()})
    return out


def truth_signals(dataset: Dataset, run_id: str) -> dict[str, np.ndarray]:
    """Noise-free signals of run ``run_id`` on the 5 ms simulation grid.

    The file is checked against the SHA-256 that truth.json lists, if it lists one. A dataset
    made in memory (:func:`bikeopt.data.synthetic.realize`) carries the signals in its truth's
    ``signal_arrays`` instead.

    Parameters
    ----------
    dataset : Dataset
        A dataset with ground truth, loaded from a folder (``dataset.path``) or realized in
        memory.
    run_id : str
        A run listed in the ground truth.

    Returns
    -------
    dict of str -> ndarray, shape (N_5ms,)
        The columns of ``truth/<run_id>.npy`` (module docstring), in SI units.

    Raises
    ------
    BikeoptInputError
        If the dataset has no ground truth for the run, its file is missing or its checksum
        differs.
    """
    info = _run_truth(dataset, run_id, "signals")
    if dataset.path is None and run_id in dataset.truth.get("signal_arrays", {}):
        return {k: np.array(v) for k, v in dataset.truth["signal_arrays"][run_id].items()}
    path = dataset.path / info["file"]
    if not path.is_file():
        raise BikeoptInputError("file", info["file"], f"an existing truth file ({path})",
                                str(dataset.path / "truth.json"))
    data = path.read_bytes()
    if info.get("sha256") is not None and hashlib.sha256(data).hexdigest() != info["sha256"]:
        raise BikeoptInputError("sha256", str(path), "the checksum listed in truth.json "
                                "(the file changed after it was written)")
    table = np.load(io.BytesIO(data), allow_pickle=False)
    return {name: np.ascontiguousarray(table[name]) for name in table.dtype.names}
