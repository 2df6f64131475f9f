"""``bikeopt bootstrap FIT.json``: the parametric bootstrap of a stored fit."""

from __future__ import annotations

from pathlib import Path

from bikeopt.batch.bootstrap import run_bootstrap
from bikeopt.batch.executors import ExecutorSpec
from bikeopt.batch.mark import check as check_folder
from bikeopt.batch.mark import claimed_by
from bikeopt.cli.common import at_least_two, non_negative_int, positive_int
from bikeopt.cli.outputs import folder_output
from bikeopt.estimation.result import FitResult


def register(sub) -> None:
    """Add the ``bootstrap`` subcommand to ``sub``.

    Parameters
    ----------
    sub : argparse._SubParsersAction
    """
    p = sub.add_parser("bootstrap", help="parametric bootstrap of a fit through its pipeline",
                       description="Simulate the fitted model with the remnant and sensor "
                       "noise estimated from the data, run the same resampling, FIR step and "
                       "fit on every replicate, and report bias, bias-corrected estimates and "
                       "percentile intervals. Resumable: rerun with the same options after an "
                       "interruption.")
    p.add_argument("fit", metavar="FIT.json", help="a result written by 'bikeopt run' "
                   "(OUT/fits/<task>.json)")
    p.add_argument("--replicates", type=at_least_two, default=200,
                   help="replicates, a whole number >= 2 (default 200)")
    p.add_argument("--seed", type=non_negative_int, default=0, help="seed (default 0)")
    p.add_argument("--chunk", type=positive_int, default=10,
                   help="replicates per task (default 10; what a kill can lose per worker)")
    p.add_argument("--out", help="output folder (default: beside the fit, "
                   "<fit>.bootstrap/): new, empty, or one bikeopt made (its chunks are resumed "
                   "into and its bootstrap.json rewritten; a folder of an earlier bikeopt: "
                   "'bikeopt adopt DIR' first); outside the current folder its parent must "
                   "exist")
    p.add_argument("--workers", type=positive_int, metavar="N",
                   help="local worker processes (default: every core)")
    p.add_argument("--scheduler", metavar="ADDRESS|local",
                   help="a dask.distributed scheduler address, or 'local'")
    p.add_argument("--no-resume", action="store_true",
                   help="compute every replicate again")
    p.set_defaults(func=run, resume_hint="rerun with the same options (without --no-resume) "
                   "to continue")


def run(args) -> int:
    """Run the bootstrap and print its summary.

    Parameters
    ----------
    args : argparse.Namespace

    Returns
    -------
    int
        Exit status.
    """
    out = folder_output(args.out or str(Path(args.fit).with_suffix(".bootstrap")), False)
    check_folder(out, "bootstrap", "--out", files=("bootstrap.json",))
    result = FitResult.load(args.fit)
    with claimed_by("bikeopt bootstrap"):
        content = run_bootstrap(result, out, args.replicates, args.seed,
                                ExecutorSpec(workers=args.workers, scheduler=args.scheduler),
                                chunk=args.chunk, resume=not args.no_resume, fit_file=args.fit)
    s = content["summary"]
    print(f"{content['fit']} ({content['estimator']} estimator): {s['n_replicates']} of "
          f"{content['replicates']} replicates converged; remnant "
          f"{content['noise']['remnant_std']:.3g} N m estimated from the data")
    print(f"  {'gain':<16}{'estimate':>10}{'bias':>10}{'corrected':>11}  95 % percentile"
          f"          basic (around corrected)")
    for g, v in s["estimate"].items():
        lo, hi = s["percentile"][g]
        blo, bhi = s["basic"][g]
        print(f"  {g:<16}{v:>10.4g}{s['bias'][g]:>10.3g}{s['corrected'][g]:>11.4g}  "
              f"[{lo:.4g}, {hi:.4g}]{'':>6}[{blo:.4g}, {bhi:.4g}]")
    print(f"wrote {out / 'bootstrap.json'}")
    return 0
