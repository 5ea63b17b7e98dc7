"""``vsr evolve``: the run directory, learning, bit-identical resume after SIGKILL, bad input."""

import csv
import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from vsr_evolution_pkg.cli import main
from vsr_evolution_pkg.evolution.runs import HISTORY_COLUMNS

#: A short episode with pruning inside it: tests measure the protocol, not the robots.
TINY = [
    "--pop",
    "8",
    "--duration",
    "3",
    "--t-start",
    "1",
    "--t-prune",
    "1.5",
    "--prune",
    "weight:0.5",
    "--quiet",
]


def _run(capsys: pytest.CaptureFixture, *argv: str) -> tuple[int, str, str]:
    try:
        code = main(["evolve", *argv])
    except SystemExit as exc:  # argparse's own usage errors
        code = int(exc.code or 0)
    out, err = capsys.readouterr()
    return code, out, err


def _history(path: Path, *, with_wall: bool = False) -> list[dict[str, str]]:
    with open(path / "history.csv") as fh:
        rows = list(csv.DictReader(fh))
    if not with_wall:
        for row in rows:
            row.pop("wall_s")
    return rows


def _one_line_error(code: int, err: str, *words: str) -> None:
    assert code == 2
    assert err.startswith(("vsr: error: ", "vsr evolve: error: ")), err
    assert err.count("\n") == 1, err
    for word in words:
        assert word in err, err


def test_run_directory(capsys: pytest.CaptureFixture, tmp_path: Path) -> None:
    out = tmp_path / "run"
    code, stdout, _ = _run(capsys, *TINY, "--gens", "2", "--out", str(out), "--json")
    assert code == 0
    summary = json.loads(stdout)
    assert summary["generations"] == 2 and summary["evaluations"] == 24
    assert sorted(p.name for p in out.iterdir()) == [
        ".vsr-output",  # the mark of a directory vsr wrote
        "best.json",
        "checkpoint.npz",
        "config.yaml",
        "fitness.png",
        "history.csv",
    ]
    assert summary["fitness_plot"] == str(out / "fitness.png")
    assert (out / "fitness.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    rows = _history(out, with_wall=True)
    assert list(rows[0]) == list(HISTORY_COLUMNS)
    assert [int(r["evaluations"]) for r in rows] == [8, 16, 24]
    for r in rows:
        assert float(r["worst"]) <= float(r["median"]) <= float(r["best"])
        assert r["best_terrain"].startswith("hilly-1-10-") and r["best_vx_post"] != ""
    # best.json replays in vsr simulate exactly as it was evaluated (same seed -> same terrain
    # and random pruning; batch of 8 vs batch of 1 gives the same robot)
    meta = json.loads((out / "best.json").read_text())["metadata"]
    assert meta["fitness"] == pytest.approx(float(rows[-1]["best"]), abs=0)
    code, stdout, _ = main_json(
        capsys,
        "simulate",
        "--genome",
        str(out / "best.json"),
        "--terrain",
        "hilly-1-10-rnd",
        "--seed",
        str(meta["evaluation_seed"]),
        "--duration",
        "3",
        "--t-start",
        "1",
    )
    assert code == 0
    assert stdout["vx"] == meta["fitness"] and stdout["vx_post"] == meta["vx_post"]
    assert stdout["prune"].startswith("weight:0.5")
    # config.yaml is a valid --config: resuming from it is a no-op on a finished run
    code, _, _ = _run(
        capsys, "--config", str(out / "config.yaml"), "--out", str(out), "--resume", "--quiet"
    )
    assert code == 0 and len(_history(out)) == 3


def main_json(capsys: pytest.CaptureFixture, *argv: str) -> tuple[int, dict, str]:
    code = main([*argv, "--json"])
    out, err = capsys.readouterr()
    return code, json.loads(out) if code == 0 else {}, err


def test_evals_budget_and_yaml_config(capsys: pytest.CaptureFixture, tmp_path: Path) -> None:
    cfg = tmp_path / "run.yaml"
    cfg.write_text("pop: 8\nevals: 20\nduration: 3\nt_start: 1\nprune: none\nsigma: 0.5\n")
    code, stdout, _ = _run(
        capsys, "--config", str(cfg), "--out", str(tmp_path / "a"), "--quiet", "--json"
    )
    assert code == 0 and json.loads(stdout)["evaluations"] == 24  # ⌈20/8⌉ generations of 8
    written = (tmp_path / "a" / "config.yaml").read_text()
    assert "sigma: 0.5" in written and "evals: 20" in written and "prune: none" in written
    assert _history(tmp_path / "a")[0]["best_vx_pre"] == ""  # no pruning: nothing to report
    # a flag overrides the file (the file's budget as a whole)
    code, stdout, _ = _run(
        capsys,
        "--config",
        str(cfg),
        "--gens",
        "0",
        "--pop",
        "4",
        "--out",
        str(tmp_path / "b"),
        "--quiet",
        "--json",
    )
    assert code == 0 and json.loads(stdout)["evaluations"] == 4


@pytest.mark.slow
def test_short_evolution_learns_to_walk(capsys: pytest.CaptureFixture, tmp_path: Path) -> None:
    """Centralized MLP without hidden layers on the flat: 15 generations beat random controllers."""
    out = tmp_path / "walk"
    code, _, _ = _run(
        capsys,
        "--pop",
        "16",
        "--gens",
        "15",
        "--duration",
        "10",
        "--t-start",
        "2",
        "--layers",
        "0",
        "--terrain",
        "flat",
        "--out",
        str(out),
        "--quiet",
    )
    assert code == 0
    rows = _history(out)
    random_median = float(rows[0]["median"])  # generation 0: 16 random controllers
    best = float(rows[-1]["best"])
    assert best > 0.5 and best > random_median + 0.4, (best, random_median)
    assert float(rows[-1]["median"]) > random_median  # the population moved, not one lucky robot


def _evolve_cmd(out: Path, *extra: str) -> list[str]:
    return [
        sys.executable,
        "-m",
        "vsr_evolution_pkg.cli",
        "evolve",
        *TINY,
        "--duration",
        "4",
        "--gens",
        "25",
        "--out",
        str(out),
        *extra,
    ]


@pytest.mark.e2e
@pytest.mark.slow
def test_resume_after_sigkill_is_bit_identical(tmp_path: Path) -> None:
    env = dict(os.environ, NUMBA_NUM_THREADS="1")
    ref, killed = tmp_path / "ref", tmp_path / "killed"
    subprocess.run(_evolve_cmd(ref), check=True, env=env, capture_output=True, timeout=300)
    proc = subprocess.Popen(
        _evolve_cmd(killed), env=env, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL
    )
    deadline = time.monotonic() + 120
    while not (killed / "checkpoint.npz").exists() and time.monotonic() < deadline:
        time.sleep(0.005)
    while len(_history(killed)) < 3 and time.monotonic() < deadline:  # a few generations in
        time.sleep(0.005)
    time.sleep(0.03)  # somewhere inside a generation
    proc.send_signal(signal.SIGKILL)
    proc.wait(timeout=30)
    assert proc.returncode == -signal.SIGKILL
    done = len(_history(killed))
    assert done < 26, "the run finished before it was killed: nothing was tested"
    subprocess.run(
        _evolve_cmd(killed, "--resume"), check=True, env=env, capture_output=True, timeout=300
    )
    assert (killed / "best.json").read_bytes() == (ref / "best.json").read_bytes()
    assert _history(killed) == _history(ref)  # every column but the wall time
    assert not list(killed.glob("*.tmp*"))


def test_resume_refuses_another_config(capsys: pytest.CaptureFixture, tmp_path: Path) -> None:
    out = tmp_path / "run"
    assert _run(capsys, *TINY, "--gens", "0", "--out", str(out))[0] == 0
    code, _, err = _run(
        capsys, *TINY, "--gens", "0", "--sigma", "0.2", "--out", str(out), "--resume"
    )
    _one_line_error(code, err, "another configuration")
    # a larger budget is not another configuration: it extends the run
    assert _run(capsys, *TINY, "--gens", "1", "--out", str(out), "--resume")[0] == 0
    assert len(_history(out)) == 2


def test_the_substeps_of_a_run_are_its_own_and_its_genomes(
    capsys: pytest.CaptureFixture, tmp_path: Path
) -> None:
    """--substeps N runs every episode at N: another run (another fitness), recorded in
    config.yaml and best.json, resumed only under it, and replayed at N by the genome."""
    default, four = tmp_path / "default", tmp_path / "four"
    flat = [*TINY, "--terrain", "flat"]  # a replay on the run's terrain, whatever its seed
    assert _run(capsys, *flat, "--gens", "0", "--out", str(default))[0] == 0
    assert _run(capsys, *flat, "--gens", "0", "--substeps", "4", "--out", str(four))[0] == 0
    assert "substeps" not in (default / "config.yaml").read_text()  # older runs: same hash
    assert "substeps: 4" in (four / "config.yaml").read_text()
    genome = json.loads((four / "best.json").read_text())
    assert genome["substeps"] == 4 and "substeps" not in json.loads(
        (default / "best.json").read_text()
    )
    assert _history(default) != _history(four)
    code, _, err = _run(capsys, *flat, "--gens", "1", "--out", str(four), "--resume")
    _one_line_error(code, err, "another configuration")
    config = str(four / "config.yaml")
    assert _run(capsys, "--config", config, "--gens", "1", "--out", str(four), "--resume",
                "--quiet")[0] == 0  # fmt: skip
    replay = ["simulate", "--genome", str(four / "best.json"), "--duration", "3", "--t-start",
              "1", "--terrain", "flat"]  # fmt: skip
    code, at_four, _ = main_json(capsys, *replay)
    assert code == 0 and at_four["substeps"] == 4
    assert at_four["vx"] == json.loads((four / "best.json").read_text())["metadata"]["fitness"]
    code, at_two, _ = main_json(capsys, *replay, "--substeps", "2")
    assert code == 0 and at_two["substeps"] == 2 and at_two["vx"] != at_four["vx"]


def test_the_springs_and_bodies_of_a_run_are_its_own_and_its_genomes(
    capsys: pytest.CaptureFixture, tmp_path: Path
) -> None:
    """--springs and --bodies (as vsr simulate's) choose the model of every episode: recorded
    in config.yaml and best.json only where chosen, resumed from the config, and replayed by the
    genome with its own fitness."""
    soft, squares = tmp_path / "soft", tmp_path / "squares"
    flat = [*TINY, "--terrain", "flat", "--gens", "0"]
    assert _run(capsys, *flat, "--springs", "soft", "--out", str(soft))[0] == 0
    assert _run(capsys, *flat, "--springs", "dyn4j", "--bodies", "squares", "--substeps", "2",
                "--out", str(squares))[0] == 0  # fmt: skip
    assert "springs: soft" in (soft / "config.yaml").read_text()
    assert "bodies" not in (soft / "config.yaml").read_text()
    assert "bodies: squares" in (squares / "config.yaml").read_text()
    genome = json.loads((squares / "best.json").read_text())
    assert (genome["springs"], genome["bodies"]) == ("dyn4j", "squares")
    assert "bodies" not in json.loads((soft / "best.json").read_text())
    assert _history(soft) != _history(squares)
    assert _run(capsys, "--config", str(squares / "config.yaml"), "--gens", "1", "--out",
                str(squares), "--resume", "--quiet")[0] == 0  # fmt: skip
    replay = ["simulate", "--genome", str(squares / "best.json"), "--duration", "3",
              "--t-start", "1", "--terrain", "flat"]  # fmt: skip
    code, summary, _ = main_json(capsys, *replay)
    assert code == 0 and (summary["springs"], summary["bodies"]) == ("dyn4j", "squares")
    assert summary["vx"] == json.loads((squares / "best.json").read_text())["metadata"]["fitness"]
    code, _, err = _run(capsys, *flat, "--bodies", "squares", "--out", str(tmp_path / "bad"))
    _one_line_error(code, err, "bodies 'squares' needs springs 'soft' or 'dyn4j'")


def test_a_short_run_without_t_start_is_fit_over_the_whole_episode(
    capsys: pytest.CaptureFixture, tmp_path: Path
) -> None:
    """As vsr simulate: the default t_i (20 s) past a 2 s episode's end means v_x over all of it,
    recorded as t-start 0; a t_i the user gives past the end is still refused."""
    out = tmp_path / "short"
    argv = ["--pop", "4", "--gens", "0", "--duration", "2", "--terrain", "flat", "--quiet"]
    assert _run(capsys, *argv, "--out", str(out))[0] == 0
    assert "t-start: 0.0" in (out / "config.yaml").read_text()
    assert json.loads((out / "best.json").read_text())["metadata"]["t_start"] == 0.0
    code, _, err = _run(capsys, *argv, "--t-start", "20", "--out", str(tmp_path / "bad"))
    _one_line_error(code, err, "--t-start 20", "--duration 2")


def test_corrupt_checkpoint(capsys: pytest.CaptureFixture, tmp_path: Path) -> None:
    out = tmp_path / "run"
    assert _run(capsys, *TINY, "--gens", "0", "--out", str(out))[0] == 0
    ckpt = out / "checkpoint.npz"
    ckpt.write_bytes(b"not a checkpoint")
    before = {p.name: p.read_bytes() for p in out.iterdir()}
    code, _, err = _run(capsys, *TINY, "--gens", "1", "--out", str(out), "--resume")
    _one_line_error(code, err, "corrupt checkpoint", "left in place")
    assert {p.name: p.read_bytes() for p in out.iterdir()} == before  # nothing lost


@pytest.mark.parametrize("damage", ["cut-array", "meta-not-object", "meta-edited", "flip"])
def test_a_tampered_checkpoint_is_refused_and_kept(
    capsys: pytest.CaptureFixture, tmp_path: Path, damage: str
) -> None:
    """Arrays shortened by hand, a meta that is not an object or was edited, or one flipped byte:
    refused in one line (the SHA-256 of the arrays, or the format check), nothing changed."""
    import numpy as np

    out = tmp_path / "run"
    assert _run(capsys, *TINY, "--gens", "1", "--out", str(out))[0] == 0
    ckpt = out / "checkpoint.npz"
    if damage == "flip":
        data = bytearray(ckpt.read_bytes())
        data[len(data) // 2] ^= 0x10
        ckpt.write_bytes(bytes(data))
    else:
        with np.load(ckpt, allow_pickle=False) as z:
            arrays = {k: np.array(z[k]) for k in z.files}
        if damage == "cut-array":
            name = next(k for k in arrays if arrays[k].ndim >= 1 and arrays[k].shape[0] > 1)
            arrays[name] = arrays[name][:-1]
        elif damage == "meta-not-object":
            arrays["meta"] = np.array("[1, 2]")
        else:
            meta = json.loads(str(arrays["meta"][()]))
            meta["wall_s"] = 0.0
            arrays["meta"] = np.array(json.dumps(meta))
        with ckpt.open("wb") as fh:
            np.savez(fh, **arrays)
    before = {p.name: p.read_bytes() for p in out.iterdir()}
    code, _, err = _run(capsys, *TINY, "--gens", "2", "--out", str(out), "--resume")
    _one_line_error(code, err, "corrupt checkpoint", "left in place")
    assert {p.name: p.read_bytes() for p in out.iterdir()} == before


def test_existing_out_dir_needs_resume(capsys: pytest.CaptureFixture, tmp_path: Path) -> None:
    """Someone else's directory is refused even with --resume (never clobbered without
    --force); a run's own directory needs --resume to be written again."""
    out = tmp_path / "run"
    out.mkdir()
    (out / "keep.txt").write_text("mine")
    for extra in ((), ("--resume",)):
        code, _, err = _run(capsys, *TINY, "--gens", "0", "--out", str(out), *extra)
        _one_line_error(code, err, "did not write", "keep.txt", "--force")
    assert sorted(p.name for p in out.iterdir()) == ["keep.txt"]
    own = tmp_path / "own"
    assert _run(capsys, *TINY, "--gens", "0", "--out", str(own))[0] == 0
    code, _, err = _run(capsys, *TINY, "--gens", "0", "--out", str(own))
    _one_line_error(code, err, "already exists", "--resume")


@pytest.mark.parametrize(
    ("argv", "words"),
    [
        (["--pop", "3"], ["population size"]),
        (["--sigma", "0"], ["--sigma"]),
        (["--gens", "1", "--evals", "8"], ["not allowed with"]),
        (["--t-start", "3"], ["--t-start"]),
        (["--t-prune", "5"], ["--t-prune"]),
        (["--controller", "sinusoid:1:0.5"], ["neural controller"]),
        (["--genome", "random:1"], ["--genome"]),
        (["--terrain", "bumpy"], ["unknown terrain"]),
        (["--seed", "-1"], ["--seed", "an integer in [0, 9223372036854775807]"]),
        (["--seed", str(2**63)], ["--seed", "an integer in [0, 9223372036854775807]"]),
        (["--prune", "bogus:0.5"], ["bogus"]),
        (["--substeps", "1"], ["bad substeps 1", "2..64"]),  # the explicit springs diverge
        (["--substeps", "65"], ["bad substeps 65", "2..64"]),
    ],
)
def test_bad_input(
    capsys: pytest.CaptureFixture, tmp_path: Path, argv: list[str], words: list[str]
) -> None:
    code, _, err = _run(capsys, *TINY, "--gens", "0", "--out", str(tmp_path / "r"), *argv)
    _one_line_error(code, err, *words)


@pytest.mark.parametrize(
    ("text", "words"),
    [
        ("pop: 8\nbogus: 1\n", ["unknown key 'bogus'", "allowed are"]),
        ("sigma: -1\n", ["sigma"]),
        ("layers: [1, 2]\n", ["single value"]),
        ("- 1\n- 2\n", ["mapping"]),
        ("pop: : :\n", ["not valid YAML"]),
        ("resume: true\n", ["unknown key 'resume'"]),
    ],
)
def test_bad_config_file(
    capsys: pytest.CaptureFixture, tmp_path: Path, text: str, words: list[str]
) -> None:
    cfg = tmp_path / "c.yaml"
    cfg.write_text(text)
    code, _, err = _run(
        capsys, *TINY, "--gens", "0", "--config", str(cfg), "--out", str(tmp_path / "r")
    )
    _one_line_error(code, err, *words)


def test_unwritable_out(capsys: pytest.CaptureFixture, tmp_path: Path) -> None:
    blocker = tmp_path / "file"
    blocker.write_text("")
    code, _, err = _run(capsys, *TINY, "--gens", "0", "--out", str(blocker / "run"))
    _one_line_error(code, err, "cannot write the run directory")
    code, _, err = _run(capsys, *TINY, "--gens", "0", "--out", str(blocker))
    _one_line_error(code, err, "not a directory")


def test_bench_evolve_projects_the_run() -> None:
    from vsr_evolution_pkg.workflows.benchmarks import evolution_throughput

    result = evolution_throughput(n_pop=4, generations=2, duration_s=2, t_start_s=1, t_prune_s=1)
    assert result.generation_s > 0
    # both are rounded (the run to 0.1 s, a generation to 0.1 ms): a fast generation's 1 %
    # is smaller than the rounding, so the rounding's own error is allowed on top
    assert result.projected_run_s == pytest.approx(
        417 * result.generation_s, rel=0.01, abs=0.05 + 417 * 0.00005
    )


def test_random_pruning_of_a_distributed_controller_replays(
    capsys: pytest.CaptureFixture, tmp_path: Path
) -> None:
    """Each evaluation's seed fixes its terrain and its random pruning: simulate reproduces it."""
    out = tmp_path / "run"
    code, _, _ = _run(
        capsys,
        *TINY,
        "--pop",
        "4",
        "--gens",
        "1",
        "--prune",
        "random:0.5",
        "--controller",
        "hetero-distributed",
        "--out",
        str(out),
    )
    assert code == 0
    meta = json.loads((out / "best.json").read_text())["metadata"]
    code, summary, _ = main_json(
        capsys,
        "simulate",
        "--genome",
        str(out / "best.json"),
        "--terrain",
        "hilly-1-10-rnd",
        "--seed",
        str(meta["evaluation_seed"]),
        "--duration",
        "3",
        "--t-start",
        "1",
    )
    assert code == 0 and summary["prune"].startswith("random")
    assert summary["vx"] == meta["fitness"]


def test_bench_evolve_projects_the_campaigns() -> None:
    from vsr_evolution_pkg.workflows.benchmarks import campaign_projection

    out = campaign_projection(probe_s=1.0, campaigns=("rq3",))
    rq3 = out["campaigns"]["rq3"]
    # without pruning, pruned once (weight, random) and re-pruned every step (abs-signal-mean
    # under the campaigns' 2d-vsr-sim profile)
    assert out["configurations"] == 3 and rq3["runs"] == 260
    assert rq3["cpu_h"] > 0
    assert rq3["wall_h"] == pytest.approx(rq3["cpu_h"] / out["cores"], abs=0.01)


def test_another_commands_directory_is_refused_by_name(
    capsys: pytest.CaptureFixture, tmp_path: Path
) -> None:
    """An --out that vsr marked for another command (here a static experiment) is not a run to
    resume: the error names what it is, and nothing in it changes."""
    from vsr_sim_pkg.files import claim_output_dir

    static = claim_output_dir(tmp_path / "static", "static experiment")
    (static / "results.csv").write_text("x\n")
    before = sorted(p.name for p in static.iterdir())
    for extra in ([], ["--resume"]):
        code, _, err = _run(capsys, *TINY, "--gens", "0", "--out", str(static), *extra)
        _one_line_error(code, err, "is a vsr static experiment, not a run directory")
    assert sorted(p.name for p in static.iterdir()) == before
