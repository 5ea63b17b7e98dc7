"""``vsr campaign``: runs, resume, executors, statistics and figures, at a scale of seconds."""

import json
import math
import random
from dataclasses import replace
from pathlib import Path

import pytest
from scipy.stats import mannwhitneyu

from vsr_evolution_pkg.cli import main
from vsr_evolution_pkg.experiments.campaigns import CAMPAIGNS, run_campaign
from vsr_evolution_pkg.experiments.specs import SCALES, RunSpec, grid_runs
from vsr_evolution_pkg.experiments.stats import baseline_tests, read_rows, write_stats

TEST = SCALES["test"]


def _cli(capsys: pytest.CaptureFixture, *argv: str) -> tuple[int, str, str]:
    try:
        code = main(["campaign", *argv])
    except SystemExit as exc:
        code = int(exc.code or 0)
    out, err = capsys.readouterr()
    return code, out, err


def test_rq1_cli_outputs_and_resume(capsys: pytest.CaptureFixture, tmp_path: Path) -> None:
    out = tmp_path / "rq1"
    code, stdout, _ = _cli(capsys, "rq1", "--scale", "test", "--out", str(out), "--json")
    assert code == 0
    summary = json.loads(stdout)
    runs = grid_runs(TEST, TEST.architectures)
    assert summary["runs"] == len(runs) == 6 and summary["ran"] == 6
    for name in ("results.csv", "stats.csv", "stats-summary.txt", "rq1.png"):
        assert (out / name).stat().st_size > 0, name
    assert (out / "rq1.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    rows = read_rows(out / "results.csv")
    assert [r["run_id"] for r in rows] == [r.run_id for r in runs]
    for r in rows:
        assert int(r["evaluations"]) == (TEST.generations + 1) * TEST.pop
        assert math.isfinite(float(r["best"]))
        assert (r["vx_post"] == "") == (r["criterion"] == "none")
        assert sorted(p.name for p in (out / "runs" / r["run_id"]).iterdir()) == [
            ".vsr-output",  # the mark of a directory vsr wrote
            "best.json",
            "checkpoint.npz",
            "config.yaml",
            "history.csv",
            "result.json",
        ]
    stats = read_rows(out / "stats.csv")
    assert [s["variant"] for s in stats] == ["weight:0.5", "random:0.5"]
    assert all(s["n_variant"] == s["n_baseline"] == str(TEST.seeds) for s in stats)
    assert "of 2 comparisons" in (out / "stats-summary.txt").read_text()
    before = (out / "results.csv").read_text()
    stamp = {
        r["run_id"]: (out / "runs" / r["run_id"] / "result.json").stat().st_mtime_ns for r in rows
    }
    # Re-running skips every finished run (their files are untouched) and gives the same table.
    code, stdout, _ = _cli(capsys, "rq1", "--scale", "test", "--out", str(out), "--json")
    assert code == 0 and json.loads(stdout)["skipped"] == 6
    assert (out / "results.csv").read_text() == before
    assert stamp == {k: (out / "runs" / k / "result.json").stat().st_mtime_ns for k in stamp}


def test_unfinished_run_resumes(tmp_path: Path) -> None:
    """A run killed mid-way (a checkpoint, no result.json) continues to the uninterrupted result."""
    import shutil

    from vsr_evolution_pkg.evolution.runs import run_evolution

    small = replace(TEST, criteria=("weight",), seeds=1, generations=2)
    ref = run_campaign("rq1", small, tmp_path / "a", progress=False)
    assert ref["ran"] == 2
    out = tmp_path / "b"
    run_campaign("rq1", small, out, progress=False)
    spec = RunSpec("biped-4x3", "centralized", 0, "weight", 0.5, 0)
    victim = out / "runs" / spec.run_id
    shutil.rmtree(victim)
    run_evolution(spec.config(replace(small, generations=1)), victim, progress=False)
    again = run_campaign("rq1", small, out, progress=False)
    assert again["ran"] == 1 and again["skipped"] == 1
    assert (out / "results.csv").read_text() == (tmp_path / "a" / "results.csv").read_text()


def test_local_pool_and_dask_give_identical_results(tmp_path: Path) -> None:
    scale = replace(TEST, criteria=("random",))
    run_campaign("rq1", scale, tmp_path / "serial", progress=False)
    run_campaign(
        "rq1",
        scale,
        tmp_path / "dask",
        executor="dask",
        workers=2,
        dask_processes=False,
        progress=False,
    )
    reference = (tmp_path / "serial" / "results.csv").read_text()
    assert (tmp_path / "dask" / "results.csv").read_text() == reference
    assert (tmp_path / "dask" / "stats.csv").read_text() == (
        tmp_path / "serial" / "stats.csv"
    ).read_text()


def test_process_pool_gives_identical_results(tmp_path: Path) -> None:
    scale = replace(TEST, criteria=("random",))
    run_campaign("rq1", scale, tmp_path / "serial", progress=False)
    run_campaign("rq1", scale, tmp_path / "pool", workers=2, progress=False)
    assert (tmp_path / "pool" / "results.csv").read_text() == (
        tmp_path / "serial" / "results.csv"
    ).read_text()


def test_unreachable_dask_address(capsys: pytest.CaptureFixture, tmp_path: Path) -> None:
    code, stdout, err = _cli(
        capsys,
        "rq1",
        "--scale",
        "test",
        "--out",
        str(tmp_path / "c"),
        "--executor",
        "dask",
        "--address",
        "tcp://127.0.0.1:1",
        "--timeout",
        "1",
    )
    assert code == 2 and stdout == ""
    assert err.startswith("vsr: error: cannot reach the Dask scheduler") and err.count("\n") == 1
    assert not (tmp_path / "c").exists()  # refused before the campaign's directory was made


def test_bad_input(capsys: pytest.CaptureFixture, tmp_path: Path) -> None:
    code, _, err = _cli(capsys, "rq9", "--out", str(tmp_path / "x"))
    assert code == 2 and "invalid choice" in err
    (tmp_path / "file").write_text("")
    code, _, err = _cli(capsys, "rq1", "--scale", "test", "--out", str(tmp_path / "file"))
    assert code == 2 and "is a file" in err and err.count("\n") == 1
    code, _, err = _cli(
        capsys,
        "rq1",
        "--scale",
        "test",
        "--out",
        str(tmp_path / "y"),
        "--address",
        "tcp://127.0.0.1:1",
    )
    assert code == 2 and "--executor dask" in err


def test_other_campaign_in_same_directory_is_refused(tmp_path: Path) -> None:
    scale = replace(TEST, criteria=("weight",), seeds=1)
    run_campaign("rq1", scale, tmp_path, progress=False)
    from vsr_sim_pkg.errors import VsrInputError

    with pytest.raises(VsrInputError, match="another campaign"):
        run_campaign("rq1", replace(scale, seeds=2), tmp_path, progress=False)


def test_post_pruning_and_rq2(tmp_path: Path) -> None:
    scale = replace(TEST, criteria=("weight",))
    post = run_campaign("post-pruning", scale, tmp_path / "post", progress=False)
    assert post["figures"] == ["post-pruning.png"] and post["comparisons"] == 1
    rows = read_rows(tmp_path / "post" / "results.csv")
    # baselines: unpruned + the 1 variant; pruned runs: their own pruning only
    assert len(rows) == 2 * scale.seeds + scale.seeds
    rq2 = run_campaign("rq2", scale, tmp_path / "rq2", progress=False)
    assert (tmp_path / "rq2" / "rq2.png").exists() and rq2["comparisons"] == 1
    r = read_rows(tmp_path / "rq2" / "results.csv")[0]
    per_terrain = [float(r[f"vx_{t}"]) for t in scale.terrains or ()]
    assert float(r["vx_terrains"]) == pytest.approx(sum(per_terrain) / len(per_terrain))


def test_paper_scale_is_the_papers() -> None:
    paper = SCALES["paper"]
    assert (
        paper.pop,
        paper.generations,
        paper.seeds,
        paper.duration_s,
        paper.t_start_s,
        paper.t_prune_s,
    ) == (48, 416, 10, 60.0, 20.0, 20.0)
    assert len(CAMPAIGNS["rq1"].runs(paper)) == 1170
    assert len(CAMPAIGNS["post-pruning"].runs(paper)) == 390
    run = CAMPAIGNS["rq1"].runs(paper)[0]
    assert run.config(paper).total_evaluations == 20016
    assert len({r.seed for r in CAMPAIGNS["rq1"].runs(paper)}) == 1170  # seeds from identity
    assert (
        RunSpec("biped-4x3", "centralized", 1, "weight", 0.5, 3).seed
        == RunSpec("biped-4x3", "centralized", 1, "weight", 0.5, 3).seed
    )


def test_stats_match_scipy(tmp_path: Path) -> None:
    rng = random.Random(1)
    rows = []
    for arch in ("centralized", "homo-distributed"):
        for crit, rate, shift in (("none", 0.0, 0.0), ("weight", 0.5, 0.1), ("random", 0.75, 1.0)):
            for s in range(10):
                rows.append(
                    {
                        "morphology": "biped-4x3",
                        "architecture": arch,
                        "layers": 1,
                        "criterion": crit,
                        "rate": rate,
                        "best": rng.gauss(-shift, 0.3),
                        "seed_index": s,
                    }
                )
    tests = baseline_tests(rows, "best")
    assert len(tests) == 4
    for t in tests:
        arch = t["group"].split("/")[1]
        crit, rate = t["variant"].split(":")

        def values(c: str, r: float, arch: str = arch) -> list[float]:
            return [
                x["best"]
                for x in rows
                if x["architecture"] == arch and x["criterion"] == c and x["rate"] == r
            ]

        ref = mannwhitneyu(values(crit, float(rate)), values("none", 0.0), alternative="two-sided")
        assert t["U"] == pytest.approx(ref.statistic) and t["p"] == pytest.approx(ref.pvalue)
        assert t["n_variant"] == t["n_baseline"] == 10
    summary = write_stats(tmp_path, tests)
    k = sum(t["p"] > 0.05 for t in tests)
    assert summary["not_significant"] == k and summary["comparisons"] == 4
    assert f"in {k} of 4 comparisons" in (tmp_path / "stats-summary.txt").read_text()
    assert len(read_rows(tmp_path / "stats.csv")) == 4


@pytest.mark.e2e
@pytest.mark.slow
def test_dask_worker_lost_mid_run_is_retried(tmp_path: Path) -> None:
    """SIGKILL the only worker in the middle of a run: Dask retries the task on the restarted
    worker, the run continues from its checkpoint, and the table is that of an undisturbed run."""
    import os
    import signal
    import threading
    import time

    from distributed import LocalCluster

    scale = replace(TEST, criteria=(), seeds=1, generations=40)  # one baseline run, ~2 s
    run_campaign("rq1", scale, tmp_path / "ref", progress=False)
    with LocalCluster(
        n_workers=1, threads_per_worker=1, processes=True, dashboard_address=None
    ) as cluster:
        box: dict[str, object] = {}
        thread = threading.Thread(
            target=lambda: box.update(
                summary=run_campaign(
                    "rq1",
                    scale,
                    tmp_path / "dask",
                    executor="dask",
                    address=cluster.scheduler_address,
                    progress=False,
                )
            )
        )
        thread.start()
        history = (
            tmp_path / "dask" / "runs" / CAMPAIGNS["rq1"].runs(scale)[0].run_id / "history.csv"
        )
        deadline = time.monotonic() + 60
        while time.monotonic() < deadline and (
            not history.exists() or len(history.read_text().splitlines()) < 4
        ):
            time.sleep(0.05)
        assert history.exists(), "the run never started"
        pid = next(iter(cluster.workers.values())).process.pid
        os.kill(pid, signal.SIGKILL)
        thread.join(timeout=120)
        assert not thread.is_alive()
    assert box["summary"]["ran"] == 1
    assert (tmp_path / "dask" / "results.csv").read_text() == (
        tmp_path / "ref" / "results.csv"
    ).read_text()


_INTERRUPTIBLE = """
import sys
from dataclasses import replace
from vsr_evolution_pkg.experiments.campaigns import run_campaign
from vsr_evolution_pkg.experiments.specs import SCALES
from vsr_sim_pkg.processes import sigterm_interrupts
scale = replace(SCALES["test"], generations=int(sys.argv[2]))
with sigterm_interrupts():  # as the vsr CLI does
    run_campaign("rq1", scale, sys.argv[1], workers=2, progress=False)
"""


def _default_sigint() -> None:
    import signal

    signal.signal(signal.SIGINT, signal.SIG_DFL)


@pytest.mark.e2e
@pytest.mark.slow
@pytest.mark.parametrize("how", ["ctrl-c", "sigterm"])
def test_one_interrupt_stops_a_campaign_with_workers_and_a_rerun_resumes(
    how: str, tmp_path: Path
) -> None:
    """Ctrl-C (SIGINT to the whole process group) or SIGTERM (to the parent only) of a campaign
    with 2 workers: it exits within 10 s, no queued run starts, no worker is left, and running
    it again gives the results.csv of an uninterrupted campaign."""
    import os
    import signal
    import subprocess
    import sys
    import time

    psutil = pytest.importorskip("psutil")
    gens = 30
    out = tmp_path / "interrupted"
    proc = subprocess.Popen(
        [sys.executable, "-c", _INTERRUPTIBLE, str(out), str(gens)],
        start_new_session=True,
        stderr=subprocess.PIPE,
        text=True,
        # A shell without job control starts background commands with SIGINT ignored, and a
        # Python started so keeps it ignored (then Ctrl-C is never seen): give the campaign the
        # default disposition a terminal's foreground job has, whatever ran this test.
        preexec_fn=_default_sigint,
    )
    try:
        deadline = time.monotonic() + 120
        while not any(len(h.read_text().splitlines()) >= 4
                      for h in out.glob("runs/*/history.csv")):  # fmt: skip
            assert proc.poll() is None, proc.stderr.read()
            assert time.monotonic() < deadline, "no run got going"
            time.sleep(0.1)
        workers = psutil.Process(proc.pid).children(recursive=True)
        assert workers, "no worker processes"
        started = set(out.glob("runs/*"))
        sent = time.monotonic()
        if how == "ctrl-c":
            os.killpg(proc.pid, signal.SIGINT)
        else:
            proc.send_signal(signal.SIGTERM)
        proc.wait(timeout=10)
        assert time.monotonic() - sent < 10
        _, alive = psutil.wait_procs(workers, timeout=5)
        assert not alive, f"workers left running: {alive}"
        assert proc.returncode != 0
        # queued runs never start (at most one a worker took at the very moment of the signal)
        assert len(set(out.glob("runs/*")) - started) <= 1, "queued runs started after it"
    finally:
        if proc.poll() is None:
            os.killpg(proc.pid, signal.SIGKILL)
            proc.wait()
    assert not (out / "results.csv").exists()  # it really was interrupted
    scale = replace(TEST, generations=gens)
    run_campaign("rq1", scale, out, workers=2, progress=False)
    run_campaign("rq1", scale, tmp_path / "ref", progress=False)
    assert (out / "results.csv").read_text() == (tmp_path / "ref" / "results.csv").read_text()
