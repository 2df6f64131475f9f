"""Issue 8 acceptance, end to end: raw logs -> states -> FIR -> VDROP gray box, against the truth.

Ground truth: a synthetic lateral dataset (:mod:`bikeopt.data.synthetic`, seed 1, two riders at
the lowest and highest thesis speeds, 2.8 and 5.7 m/s, haptics on, 60 s runs at 1 kHz). Its
noise-free truth signals are turned into raw steer-by-wire logs with the default sensor model
(:mod:`bikeopt.sensors.synthdir`: gyroscope bias and noise, accelerometer, magnetometer with hard
iron, 13-bit encoders, double-PD motor torques, quantized force transducer), which the default
conversion (:func:`bikeopt.sensors.pipeline.convert`) turns back into a dataset. The VDROP
haptics-on problem (eq. 3.12, 4 starts) is fitted once to the original dataset (the
ground-truth states plus the generator's white sensor noise) and once to the converted one;
every gain must agree within 5 % of the ground-truth-state fit, and a gain at a bound in both
fits must sit at the same bound.

Each rider is fitted to its own IRFs (``NonparametricOutputs(rider=...)``, as chapter 4 does)
rather than to the median rider: the median rider is chosen from the IRFs, so the two datasets
could pick different riders and the comparison would not be of like with like.

What the comparison can resolve: refitting the original dataset with a second, independent
draw of the generator's sensor noise moves the gains by 0.6 % (median) and at most 3.3 %
(24 rider-speed cases, seeds 3-5; docs/sensors.md, "Accuracy checks"). The default conversion
(kinematic roll pseudo measurement, Kalman smoothers for roll and heading) is at that level:
median 0.5 %, at most 3.4 % over the same 24 cases.
"""

from dataclasses import replace

import pytest

from bikeopt.data import load_dataset, synthetic, write_dataset
from bikeopt.estimation import FitSettings, NonparametricOutputs, fit
from bikeopt.model import riders
from bikeopt.sensors import pipeline, synthdir
from bikeopt.thesis.conditions import lateral_problem

SPEEDS = (2.8, 5.7)
RIDERS = 2
SEED = 1
RELATIVE = 0.05
"""Issue 8: converted logs give gains within 5 % of those fitted to the ground-truth states."""


def _problem(dataset, rider, speed):
    return lateral_problem(riders.vdrop(), "haptics-on", speed,
                           data=NonparametricOutputs(dataset=str(dataset), rider=rider))


def _fit(dataset, rider, speed):
    result = fit(_problem(dataset, rider, speed), FitSettings(starts=4, seed=0))
    if result.n_converged == 0:
        # pytest.fail, not assert: the expected failure below is the criterion's AssertionError
        pytest.fail(f"no converged start for {rider} at {speed:g} m/s on {dataset}")
    return result


def _bound_side(value, lower, upper):
    return "lower" if abs(value - lower) <= abs(value - upper) else "upper"


def _disagreements(reference, converted, label):
    """Gains outside the criterion, as readable lines."""
    model = riders.vdrop()
    lines = []
    for gain, ref in reference.estimates.items():
        got = converted.estimates[gain]
        if gain in reference.at_bound and gain in converted.at_bound:
            lower, upper = model.bounds_of(gain)
            if _bound_side(ref, lower, upper) != _bound_side(got, lower, upper):
                lines.append(f"{label} {gain}: at opposite bounds ({ref:.4g}, {got:.4g})")
            continue
        if not abs(got - ref) <= RELATIVE * abs(ref):
            lines.append(f"{label} {gain}: converted {got:.4g}, ground-truth states {ref:.4g} "
                         f"({(got - ref) / abs(ref):+.1%})")
    return lines


@pytest.fixture(scope="module")
def chain(tmp_path_factory):
    """Original dataset, converted dataset, and the fits to the original (per speed, rider)."""
    root = tmp_path_factory.mktemp("end_to_end")
    with pytest.MonkeyPatch.context() as mp:
        # The FIR products go to $BIKEOPT_CACHE: keep them inside this module's folder.
        mp.setenv("BIKEOPT_CACHE", str(root / "cache"))
        settings = synthetic.default_settings("lateral", riders=RIDERS, seed=SEED,
                                              speeds=SPEEDS, conditions=("haptics-on",),
                                              duration=60.0)
        original = synthetic.synthesize(settings, root / "original", workers=1)
        dataset = load_dataset(original)
        synthdir.write_synthetic_raw_dir(root / "raw", synthdir.truths_from_dataset(dataset),
                                         seed=SEED + 1, truth_source=original)
        converted = pipeline.convert(root / "raw", root / "converted")
        names = sorted({run.rider for run in dataset.runs})
        assert len(names) == RIDERS
        reference = {(v, r): _fit(original, r, v) for v in SPEEDS for r in names}
        yield dict(root=root, original=dataset, converted=converted, reference=reference)


def _compare(chain, dataset):
    failures, table = [], []
    for (speed, rider), reference in chain["reference"].items():
        result = _fit(dataset, rider, speed)
        label = f"{speed:g} m/s {rider}"
        table.append(f"{label}: ground-truth states {reference.estimates}, converted "
                     f"{result.estimates}")
        failures += _disagreements(reference, result, label)
    return failures, table


@pytest.mark.slow
def test_converted_raw_logs_give_the_gains_of_the_ground_truth_states(chain):
    failures, table = _compare(chain, chain["converted"])
    assert not failures, "\n".join(failures + ["", *table])


@pytest.mark.slow
def test_converted_states_other_than_heading_give_the_gains_of_the_ground_truth_states(chain):
    # The same chain with only psi taken from the ground-truth-state dataset: roll, steer,
    # rider torque, force and their FIRs from the raw logs meet the 5 % criterion on their
    # own, whatever the heading estimate (the most sensitive channel, docs/sensors.md).
    converted = load_dataset(chain["converted"])
    original = {run.run_id: run for run in chain["original"].runs}
    runs = [replace(run, signals={**run.signals, "psi": original[run.run_id]["psi"]})
            for run in converted.runs]
    hybrid = write_dataset(chain["root"] / "converted-with-original-psi", runs)
    failures, table = _compare(chain, hybrid)
    assert not failures, "\n".join(failures + ["", *table])
