"""``vsr campaign NAME``: one of the paper's experiments, every run, its statistics and figures.

Campaigns
---------
``rq1``
    §5.2, Figure 6: 3 architectures (centralized, homo-, hetero-distributed) × n_layers ∈ {0, 1, 2}
    × (weight, abs-signal-mean, random at ρ ∈ {0.125, 0.25, 0.5, 0.75} + the no-pruning
    baseline) × seeds, biped-4x3, evolved on random hilly terrains (1170 runs at paper scale).
``post-pruning``
    §5.2.3, Figure 8: the centralized runs; each best re-assessed on a new random hilly terrain
    with the pruning it evolved with, the baselines' bests also with every pruning variant.
    Its runs are rq1's centralized runs (same identities, seeds and budgets): copy
    ``RQ1_OUT/runs/biped-4x3.centralized.*`` into ``OUT/runs/`` first and only the
    re-assessments are computed (their evolutions resume from finished checkpoints).
``rq2``
    §5.3, Figure 10: the rq1 runs; each best re-assessed on the 17 terrains with its own pruning.

Scales change the budgets only: ``paper`` = n_pop 48, 416 generations (20 000 evaluations), 10
seeds, 60 s episodes, t_i = t_p = 20 s; ``smoke`` = n_pop 12, 15 generations, 4 seeds (the
fewest with which a Mann–Whitney U test can give p <= 0.05), 15 s episodes, t_i = t_p = 5 s
(rq1: 468 runs, about 37 CPU-minutes: 30 min with ``--workers 2`` on a 2-core VM, a few
minutes with ``--workers 8``); ``test`` = seconds, for the test suite
(centralized, n_layers 0, weight/random at ρ = 0.5 only).

The campaign directory ``OUT``::

    runs/<run-id>/        one ``vsr evolve`` run directory each (config.yaml, history.csv,
                          best.json, checkpoint.npz) + result.json once finished
    results.csv           one row per run (post-pruning: per run × re-assessment)
    stats.csv             Mann–Whitney U (two-sided) of each variant vs its baseline
    stats-summary.txt     "p > 0.05 in K of N comparisons", as the paper reports it
    rq1.png | post-pruning.png | rq2.png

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
    from vsr_evolution_pkg.campaigns import run_campaign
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

from vsr_evolution_pkg.cli.common import add_json_argument, positive_float, positive_int, print_json

CAMPAIGN_NAMES = ("rq1", "post-pruning", "rq2")
SCALE_NAMES = ("smoke", "paper", "test")


def register(subparsers: argparse._SubParsersAction) -> None:
    doc = __doc__ or ""
    parser = subparsers.add_parser(
        "campaign", help="run one of the paper's experiments (runs, statistics, figures)",
        description=doc.split("Campaigns\n")[0].strip() + "\n\n" + "Campaigns\n" +
        doc.split("Campaigns\n")[1],
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    parser.add_argument("name", metavar="NAME", choices=CAMPAIGN_NAMES,
                        help="campaign: " + ", ".join(CAMPAIGN_NAMES))
    parser.add_argument("--scale", choices=SCALE_NAMES, default="smoke",
                        help="budgets: smoke (minutes), paper (the paper's; a cluster), test "
                        "(seconds); default: %(default)s")
    parser.add_argument("--out", required=True, metavar="DIR",
                        help="campaign directory (created; an existing one is resumed)")
    parser.add_argument("--executor", choices=("local", "dask"), default="local",
                        help="local process pool (default) or Dask distributed")
    parser.add_argument("--address", default=None, metavar="ADDR",
                        help="Dask scheduler, e.g. tcp://host:8786 (default: a LocalCluster)")
    parser.add_argument("--workers", type=positive_int, default=1, metavar="N",
                        help="runs at a time: local processes, or LocalCluster workers; "
                        "default: 1 (local: inside this process)")
    parser.add_argument("--timeout", type=positive_float, default=10.0, metavar="SECONDS",
                        help="how long to try reaching --address; default: %(default)s s")
    parser.add_argument("--quiet", action="store_true", help="no progress bar on stderr")
    add_json_argument(parser)
    parser.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    from vsr_evolution_pkg.campaigns import run_campaign
    from vsr_sim_pkg.errors import VsrInputError

    if args.address is not None and args.executor != "dask":
        raise VsrInputError("--address needs --executor dask")
    summary = run_campaign(args.name, args.scale, args.out, executor=args.executor,
                           workers=args.workers, address=args.address, timeout_s=args.timeout,
                           progress=not args.quiet)
    if args.json:
        print_json(summary)
    else:
        print(f"campaign {summary['campaign']} ({summary['scale']}): {summary['runs']} runs "
              f"({summary['skipped']} already done) in {summary['out']}; "
              f"{summary['stats_summary']}; figures: {', '.join(summary['figures'])}")
    return 0
