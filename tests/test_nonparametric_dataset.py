"""FIR identification of synthetic datasets against the closed loop's true impulse response.

The synthetic runs are recorded at 1 kHz with ``w`` held over each 5 ms simulation step
(bikeopt.data.recording). For such an input, an IRF ``h`` at 1 kHz and the 5 ms closed loop's
response to a unit impulse (``w_0 = 1/dt``, so that ``y_p = h5(p)`` in the scaling of eq. 2.3)
are related exactly by a block mean: the 1 kHz response to a held unit step pulse at sample
``5p`` is ``dt1 sum_{l=0..4} h(5p - l)``, which must equal ``dt5 h5(p)``, so
``h5(p) = mean(h(5p-4), ..., h(5p))`` (zero before lag 0).
"""

from dataclasses import replace

import numpy as np
import pytest

from bikeopt.data import SIGNALS, Dataset, Run, default_dataset, load_dataset, recording, synthetic
from bikeopt.errors import BikeoptInputError
from bikeopt.loop.closedloop import ClosedLoop
from bikeopt.nonparametric.filters import filter_irf
from bikeopt.nonparametric.groups import analyse_riders, nonparametric_dataset
from bikeopt.nonparametric.haptics import analyse_haptics
from bikeopt.nonparametric.identify import FirSettings, identify_run, identify_runs
from bikeopt.nonparametric.metrics import vaf

DT = 0.005
OUTPUTS = ("delta", "phi", "psi", "T_delta")


def true_irfs(dataset, run, n_steps):
    """Closed-loop response to w_0 = 1/dt at 5 ms: the IRF of eq. 2.3 on the 5 ms grid."""
    gains = dataset.truth["runs"][run.run_id]["gains"]
    loop = ClosedLoop(recording.plant_bicycle(dataset.kind, run.condition), run.speed,
                      recording.rider_model(dataset.kind), dt=DT)
    w = np.zeros(n_steps)
    w[0] = 1.0 / DT
    sim = loop.simulate(w, gains)
    return {o: sim[o] for o in OUTPUTS}


def block_mean(h, up, n_steps):
    """``mean(h[up p - up + 1 .. up p])`` for p = 0 .. n_steps - 1 (see the module notes)."""
    padded = np.concatenate((np.zeros(up - 1), h))[: n_steps * up]
    return padded.reshape(n_steps, up).mean(axis=1)


@pytest.fixture(scope="module")
def clean(tmp_path_factory):
    """Two riders at 5.7 m/s, both conditions, no remnant and no sensor noise."""
    settings = synthetic.default_settings(
        "lateral", riders=2, speeds=(5.7,), remnant_std=0.0,
        sensor_std={name: 0.0 for name in SIGNALS})
    path = synthetic.synthesize(settings, tmp_path_factory.mktemp("clean") / "data")
    return load_dataset(path)


@pytest.mark.slow
def test_noise_free_irfs_match_the_true_closed_loop_impulse_response(clean):
    # An IRF long enough for the closed loop's slowest modes to die out: the least-squares
    # taps then reproduce the model exactly (no filtering needed).
    # (The slowest, haptics-off 5.7 m/s, decays with a time constant of about 2.5 s.)
    settings = FirSettings(length=20.0)
    n = int(round(20.0 / DT))
    for run in clean.runs:
        fir = identify_run(run, settings)
        truth = true_irfs(clean, run, n)
        for o in OUTPUTS:
            est = block_mean(fir.irf[o], 5, n)
            assert vaf(truth[o], est) > 99.9, (run.run_id, o)


@pytest.mark.slow
def test_thesis_length_filtered_irfs_on_noise_free_runs(clean):
    """At T = 3.08 s, filtered at 10 Hz (3.2 steps 1-2), against the true IRF through the same
    filter: the filter removes true content above 10 Hz (haptics-off steer torque), which is
    its purpose, so it is applied to both. What remains is the truncation bias: the 5.7 m/s
    responses have up to 4 % (22 % for haptics-off torque) of their peak left at 3.08 s."""
    n = 616
    for run in clean.runs:
        fir = identify_run(run)
        truth = true_irfs(clean, run, n)
        for o in OUTPUTS:
            est = block_mean(fir.filtered[o], 5, n)
            assert vaf(filter_irf(truth[o], 1 / DT), est) > 99.8, (run.run_id, o)


@pytest.mark.slow
def test_default_noisy_dataset_filtered_irfs_above_95_percent():
    """Issue 5 acceptance on the default lateral dataset (160 runs, remnant and sensor noise).

    Roll, steer and heading pass on every run, torque on every haptics-on run (haptics-off
    torque IRFs are weaker: docs/nonparametric.md).
    """
    dataset = default_dataset("lateral")
    firset = identify_runs(dataset)
    assert not firset.exclusions
    n = 616
    for fir, run in zip(firset.runs, dataset.runs, strict=True):
        truth = true_irfs(dataset, run, n)
        scores = {o: vaf(truth[o], block_mean(fir.filtered[o], 5, n)) for o in OUTPUTS}
        assert min(scores["phi"], scores["delta"], scores["psi"]) > 95.0, (run.run_id, scores)
        if run.condition == "haptics-on":
            assert scores["T_delta"] > 95.0, (run.run_id, scores)


@pytest.fixture(scope="module")
def analysed(clean):
    firset = identify_runs(clean)
    return firset, analyse_riders(firset, clean)


@pytest.mark.slow
def test_nonparametric_output_is_the_median_irf_convolved_with_w(clean, analysed):
    firset, analysis = analysed
    for group in analysis.groups:
        best = group.median.rider
        for run in clean.select(subset=group.subset, condition=group.condition).runs:
            h = firset.run(f"{best}_v5.7_{group.condition}").filtered["delta"]
            expected = np.convolve(run["w"], h)[: run.n_samples] / run.sample_rate
            np.testing.assert_allclose(analysis.nonparametric[run.run_id]["delta"], expected,
                                       rtol=0, atol=1e-9 * np.abs(expected).max())


@pytest.mark.slow
def test_nonparametric_dataset_replaces_only_the_identified_outputs(clean, analysed):
    _, analysis = analysed
    derived = nonparametric_dataset(analysis, clean)
    assert len(derived.runs) == len(clean.runs)
    for run, new in zip(clean.runs, derived.runs, strict=True):
        for name in ("w", "phidot", "deltadot", "speed"):
            np.testing.assert_array_equal(new[name], run[name])
        for o in OUTPUTS:
            np.testing.assert_array_equal(new[o], analysis.nonparametric[run.run_id][o])


def _with_signal(run, name, values, run_id=None, condition=None):
    signals = dict(run.signals)
    signals[name] = values
    return replace(run, run_id=run_id or run.run_id, condition=condition or run.condition,
                   signals=signals)


@pytest.mark.slow
def test_a_poorly_fitted_run_is_excluded_with_its_reason(clean):
    bad_id = clean.runs[0].run_id
    noise = np.random.default_rng(0).standard_normal(clean.runs[0].n_samples) * 0.05
    runs = [_with_signal(r, "delta", noise) if r.run_id == bad_id else r for r in clean.runs]
    dataset = replace(clean, runs=tuple(runs))
    firset = identify_runs(dataset)
    (exclusion,) = firset.exclusions
    assert exclusion.run_id == bad_id and exclusion.output == "delta"
    assert exclusion.vaf < 60.0 and "delta" in exclusion.reason
    analysis = analyse_riders(firset, dataset)
    bad = firset.run(bad_id)
    # Each subset of this two-rider set has one rider: its group is left without riders, and
    # the run is listed as having no non-parametric output, with the reason.
    assert (bad.subset, bad.condition) not in [(g.subset, g.condition) for g in analysis.groups]
    assert [why for i, why in analysis.missing if i == bad_id] == \
        [f"every run of {bad.subset}/{bad.condition} was excluded"]
    assert len(analysis.groups) == 3 and len(analysis.nonparametric) == 3


@pytest.mark.slow
def test_haptics_analysis_recovers_a_known_delay(clean):
    """Haptics-off runs built from haptics-on runs: steer delayed by 18 ms, roll unchanged."""
    shift = 18
    runs = []
    for r in clean.select(condition="haptics-on").runs:
        runs.append(r)
        delayed = np.concatenate((np.zeros(shift), r["delta"][:-shift]))
        runs.append(_with_signal(r, "delta", delayed, r.run_id.replace("on", "off"),
                                 "haptics-off"))
    dataset = Dataset(kind="lateral", sample_rate=clean.sample_rate, runs=tuple(runs))
    firset = identify_runs(dataset, FirSettings(outputs=("delta", "phi")))
    result = analyse_haptics(firset, dataset)
    (speed,) = result.speeds
    # Off lags on by 18 ms: positive in the sign of Fig. 2.5 (negative means "on" lags).
    assert all(d == pytest.approx(0.018, abs=1e-12) for d in speed.delay.values())
    assert all(v == pytest.approx(100.0, abs=1e-9) for v in speed.vaf_phi.values())
    # The same steer signal up to the shift has the same spectrum below 5 Hz, measured or as
    # the smoothed FIR model output (2.3.4).
    for psc_signal in ("measured", "fir"):
        (speed,) = analyse_haptics(firset, dataset, psc_signal=psc_signal).speeds
        for rider, psc in speed.psc["haptics-on"].items():
            assert speed.psc["haptics-off"][rider].x == pytest.approx(psc.x, rel=1e-3)


def test_settings_reject_unknown_outputs():
    with pytest.raises(BikeoptInputError, match="outputs"):
        FirSettings(outputs=("delta", "yaw"))


def test_settings_reject_exclusion_outputs_not_identified():
    with pytest.raises(BikeoptInputError, match="exclusion_outputs"):
        FirSettings(outputs=("delta",), exclusion_outputs=("phi",))


def test_settings_reject_thresholds_above_100_percent():
    with pytest.raises(BikeoptInputError, match="vaf_threshold"):
        FirSettings(vaf_threshold=101.0)


def test_settings_reject_unknown_vaf_form():
    with pytest.raises(BikeoptInputError, match="vaf_form"):
        FirSettings(vaf_form="r2")


def test_identify_run_rejects_an_irf_longer_than_the_run():
    t = np.arange(1000) / 1000.0
    signals = {name: np.sin(t * (i + 1)) for i, name in enumerate(SIGNALS)}
    signals["speed"] = np.full(t.size, 3.6)
    run = Run(run_id="short", rider="r", speed=3.6, condition="haptics-on",
              perturbation="lateral", subset="train", sample_rate=1000.0, time=t,
              signals=signals)
    with pytest.raises(BikeoptInputError, match="no longer than the run"):
        identify_run(run)


def test_haptics_analysis_needs_both_conditions():
    t = np.arange(5000) / 1000.0
    rng = np.random.default_rng(0)
    signals = {name: rng.standard_normal(t.size) for name in SIGNALS}
    runs = tuple(Run(run_id=f"r{i}", rider=f"r{i}", speed=3.6, condition="haptics-on",
                     perturbation="lateral", subset="train", sample_rate=1000.0, time=t,
                     signals=signals) for i in range(2))
    dataset = Dataset(kind="lateral", sample_rate=1000.0, runs=runs)
    firset = identify_runs(dataset, FirSettings(length=0.5, vaf_threshold=-1e9))
    with pytest.raises(BikeoptInputError, match="conditions"):
        analyse_haptics(firset, dataset)
