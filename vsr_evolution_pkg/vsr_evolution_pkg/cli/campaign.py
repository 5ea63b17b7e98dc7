"""``vsr campaign NAME``: one of the paper's experiments, every run, its statistics and figures.

Campaigns
---------
``static``
    §5.1, Figures 4 and 5: ``vsr static``'s experiment (9 topologies x nets x 3 scopes x 5
    criteria x rates on random static networks), resumable per topology; stats.csv: each
    criterion's e vs the random criterion's per topology x scope x rate (paper: 10 nets, 20 rates;
    smoke: 4 nets, 8 rates).
``rq1``
    §5.2, Figure 6: 3 architectures (centralized, homo-, hetero-distributed) × n_layers ∈ {0, 1, 2}
    × (weight, abs-signal-mean, random at ρ ∈ {0.125, 0.25, 0.5, 0.75} + the no-pruning
    baseline) × seeds, biped-4x3, evolved on random hilly terrains (1170 runs at paper scale).
``rq1-worm``
    §5.2.2, Figure 7: centralized × 3 topologies × 13 variants × seeds on worm-5x2 (390 new runs
    at paper scale) beside rq1's 390 centralized biped runs (reused with ``--runs-from RQ1_OUT``);
    rows = morphology; the paper counts p > 0.05 over both (30 of 72).
``post-pruning``
    §5.2.3, Figure 8: the centralized runs; each best re-assessed on a new random hilly terrain
    with the pruning it evolved with, the baselines' bests also with every pruning variant.
``rq2``
    §5.3, Figure 10: the rq1 runs; each best re-assessed on the 17 terrains with its own pruning.
``rq3``
    §5.4, Figures 11-13: centralized, one hidden layer, biped; the t_i = t_p runs (rq1's) and
    runs evolved with the life-long fitness t_i = 5 s, t_p = 20 s, t_f = 60 s (260 runs at paper
    scale, 130 new); fig11.png fitness, fig12.png re-assessed v_x before (5-20 s) and after
    (20-60 s) pruning, fig13.png mean v_x on the 17 terrains.
``behaviour``
    §5.5, Figures 14 and 15: rq3's runs (reused with ``--runs-from RQ3_OUT``); each best
    re-assessed on flat terrain into a bag (``runs/<id>/behaviour-flat``), then ``vsr analyze``'s
    pipeline over the windows before/after pruning: fig14/ (t_i = t_p) and fig15/ (life-long)
    with features.csv, pca.csv, pca.png, scatter.png, the scatters also as fig14.png, fig15.png.

Reuse: ``--runs-from DIR`` (repeatable) names other campaign directories; a run with the same
identity (hence seed) and configuration (config.yaml, budget included) found finished there is
copied instead of evolved again, and only this campaign's re-assessments are computed. So with
rq1 done, post-pruning, rq2, rq1-worm's biped half and rq3's t_i = t_p half evolve nothing, and
behaviour evolves nothing with rq3 done. A run whose configuration differs (another scale) is
evolved afresh; the output says how many runs were reused.

Scales change the budgets only: ``paper`` = n_pop 48, 416 generations (20 000 evaluations), 10
seeds, 60 s episodes, t_i = t_p = 20 s (life-long t_i = 5 s); ``smoke`` = n_pop 12, 15
generations, 4 seeds (the fewest with which a Mann–Whitney U test can give p <= 0.05), 15 s
episodes, t_i = t_p = 5 s, life-long t_i = 1.25 s (every time at the paper's ratio to t_f; rq1:
468 runs: 11 min with ``--workers 2`` on a 2-core VM shared with other work, a few minutes
with ``--workers 8``); ``test`` = seconds, for the test suite (centralized, n_layers 0 (rq3 and
behaviour: 1), weight/random at ρ = 0.5 only). ``smoke-fig8`` is for ``post-pruning``: smoke's
15 generations are too few for Figure 8's effect (evolved-with-pruning more robust to pruning:
p > 0.05 in 36 of 36 at smoke); n_pop 12, 60 generations, 10 seeds, 15 s, centralized,
n_layers 1, weight/random at ρ 0.5/0.75 (50 runs, 5-10 CPU-minutes) shows it under ``--fidelity
described`` for weight at ρ = 0.75 (re-assessed v_x 1.15 vs 0.35 m/s, p = 0.045), not for
random; under ``2d-vsr-sim`` weight at ρ = 0.5 points that way (1.43 vs 0.35 m/s, p = 0.14).

The campaign directory ``OUT``::

    runs/<run-id>/        one ``vsr evolve`` run directory each (config.yaml, history.csv,
                          best.json, checkpoint.npz) + result.json once finished
                          (static: runs/static.n<I>.l<L>/ rows.csv + done.json per topology)
    results.csv           one row per run (post-pruning: per run × re-assessment; static: the
                          static.csv rows)
    stats.csv             Mann–Whitney U (two-sided) of each variant vs its baseline (metric,
                          group, variant, n, medians, U, p)
    stats-summary.txt     "p > 0.05 in K of N comparisons", as the paper reports it (and per
                          metric when there are several)
    fig4.png fig5.png | rq1.png | rq1-worm.png | post-pruning.png | rq2.png |
    fig11.png fig12.png fig13.png | fig14.png fig15.png (+ fig14/ fig15/)

A campaign resumes: run the same command again and finished runs are skipped, unfinished ones
continue from their last checkpoint. Each run's seed is a hash of its identity, so the results
are the same whatever the executor, the number of workers or the order.

Running a paper-scale campaign on a cluster
-------------------------------------------
Locally, ``--workers N`` runs N runs at a time in separate processes (default 1: in the ``vsr``
process itself). With Dask, one task per run::

    # on one machine: the scheduler
    dask scheduler --port 8786
    # on every compute node (one single-threaded worker per core; numba uses one thread each)
    NUMBA_NUM_THREADS=1 dask worker tcp://SCHEDULER:8786 --nworkers auto --nthreads 1
    # anywhere that shares the file system with the workers (OUT must be on it)
    vsr campaign rq1 --scale paper --out /shared/campaigns/rq1 \
        --executor dask --address tcp://SCHEDULER:8786

On SLURM, dask-jobqueue starts the workers as jobs; a small driver script does the same::

    from dask_jobqueue import SLURMCluster
    from vsr_evolution_pkg.experiments.campaigns import run_campaign
    cluster = SLURMCluster(cores=16, processes=16, memory="32GB", walltime="04:00:00")
    cluster.scale(jobs=8)
    run_campaign("rq1", "paper", "/shared/campaigns/rq1", executor="dask",
                 address=cluster.scheduler_address)

The workers write the run directories themselves, so OUT must be a path they all see. A worker
lost mid-run (pre-empted job, node failure) makes Dask retry its task elsewhere, and the run
continues from its last per-generation checkpoint; if the whole campaign is interrupted, run the
same command again. Without ``--address`` ``--executor dask`` starts a LocalCluster of
``--workers`` processes. An unreachable address is an error (exit 2) after ``--timeout`` seconds.
"""

from __future__ import annotations

import argparse

from vsr_evolution_pkg.cli.common import (
    add_force_argument,
    add_json_argument,
    positive_float,
    positive_int,
    print_json,
)
from vsr_sim_pkg.fidelity import FIDELITIES

#: = tuple(campaigns.CAMPAIGNS) (a test checks): spelled out so that --help imports no numpy.
CAMPAIGN_NAMES = ("static", "rq1", "rq1-worm", "post-pruning", "rq2", "rq3", "behaviour")
SCALE_NAMES = ("smoke", "paper", "smoke-fig8", "test")
#: = specs.CAMPAIGN_FIDELITY (a test checks), for the same reason.
CAMPAIGN_FIDELITY = "2d-vsr-sim"


def register(subparsers: argparse._SubParsersAction) -> None:
    doc = __doc__ or ""
    parser = subparsers.add_parser(
        "campaign",
        help="run one of the paper's experiments (runs, statistics, figures)",
        description=doc.split("Campaigns\n")[0].strip()
        + "\n\n"
        + "Campaigns\n"
        + doc.split("Campaigns\n")[1],
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    parser.add_argument(
        "name",
        metavar="NAME",
        choices=CAMPAIGN_NAMES,
        help="campaign: " + ", ".join(CAMPAIGN_NAMES),
    )
    parser.add_argument(
        "--scale",
        choices=SCALE_NAMES,
        required=True,
        help="budgets, required (no default: smoke is already hundreds of runs): test "
        "(seconds), smoke (minutes to tens of minutes: rq1 is 468 runs), smoke-fig8 "
        "(post-pruning's Figure 8 effect in 5-10 CPU-minutes), paper (the paper's; a cluster); "
        "each below, under 'Scales'",
    )
    parser.add_argument(
        "--out",
        required=True,
        metavar="DIR",
        help="campaign directory (created; an existing one is resumed)",
    )
    add_force_argument(parser)
    parser.add_argument(
        "--fidelity",
        choices=FIDELITIES,
        default=CAMPAIGN_FIDELITY,
        help="the model's switches where the paper's code and text differ (vision rays, touch "
        "window, tanh on inputs, round or floor of the pruned count, re-pruning every step, "
        "signal-variance compensation): 2d-vsr-sim (default: the code that made the paper's "
        "figures) or described (the paper's text); one campaign directory holds one profile",
    )
    parser.add_argument(
        "--executor",
        choices=("local", "dask"),
        default="local",
        help="local process pool (default) or Dask distributed",
    )
    parser.add_argument(
        "--address",
        default=None,
        metavar="ADDR",
        help="Dask scheduler, e.g. tcp://host:8786 (default: a LocalCluster)",
    )
    parser.add_argument(
        "--workers",
        type=positive_int,
        default=1,
        metavar="N",
        help="runs at a time: local processes, or LocalCluster workers; "
        "default: 1 (local: inside this process)",
    )
    parser.add_argument(
        "--threads",
        type=positive_int,
        default=None,
        metavar="N",
        help="threads per run, each stepping a slice of the population (results do not "
        "depend on it); default: the available cores divided among the local workers, "
        "1 with --executor dask",
    )
    parser.add_argument(
        "--timeout",
        type=positive_float,
        default=10.0,
        metavar="SECONDS",
        help="how long to try reaching --address; default: %(default)s s",
    )
    parser.add_argument(
        "--runs-from",
        action="append",
        default=[],
        metavar="DIR",
        help="another campaign directory whose finished evolutions of the same "
        "runs (same identity and configuration) are copied instead of evolved "
        "again; repeatable, the first that has a run wins",
    )
    parser.add_argument("--quiet", action="store_true", help="no progress bar on stderr")
    add_json_argument(parser)
    parser.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    from vsr_evolution_pkg.experiments.campaigns import run_campaign
    from vsr_sim_pkg.errors import VsrInputError

    if args.address is not None and args.executor != "dask":
        raise VsrInputError("--address needs --executor dask")
    summary = run_campaign(
        args.name,
        args.scale,
        args.out,
        executor=args.executor,
        workers=args.workers,
        address=args.address,
        timeout_s=args.timeout,
        progress=not args.quiet,
        runs_from=args.runs_from,
        threads=args.threads,
        force=args.force,
        fidelity=args.fidelity,
    )
    if args.json:
        print_json(summary)
    else:
        reused = f", {summary['reused']} reused from --runs-from" if args.runs_from else ""
        missed = summary.get("not_reused", {})
        if args.runs_from and (missed.get("absent") or missed.get("different")):
            reused += (
                f"; evolved here: {missed['absent']} in none of them, {missed['different']} "
                "there with another configuration (budget, scale or profile)"
            )
        print(
            f"campaign {summary['campaign']} ({summary['scale']}): {summary['runs']} runs "
            f"({summary['skipped']} already done{reused}) in {summary['out']}; "
            f"{summary['stats_summary']}; figures: {', '.join(summary['figures'])}"
        )
    return 0
