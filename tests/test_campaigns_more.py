"""``vsr campaign`` static, rq1-worm, rq3, behaviour and the reuse of runs across campaigns
(``--runs-from``), at the test scale (seconds)."""

import json
from dataclasses import replace
from pathlib import Path

import pytest
from test_campaigns import _cli  # the `vsr campaign` runner of the rq1 tests (tests/ on path)

from vsr_evolution_pkg.cli.campaign import CAMPAIGN_FIDELITY, CAMPAIGN_NAMES, SCALE_NAMES
from vsr_evolution_pkg.experiments import specs
from vsr_evolution_pkg.experiments.campaigns import CAMPAIGNS, run_campaign
from vsr_evolution_pkg.experiments.specs import SCALES
from vsr_evolution_pkg.experiments.stats import read_rows
from vsr_sim_pkg.errors import VsrInputError

TEST = SCALES["test"]
PNG = b"\x89PNG\r\n\x1a\n"


def _png(path: Path) -> bool:
    return path.read_bytes()[:8] == PNG


def _evolution_stamps(out: Path) -> dict[str, tuple[int, str]]:
    """Per run: the checkpoint's mtime and history.csv: what a new evolution would change."""
    return {
        d.name: ((d / "checkpoint.npz").stat().st_mtime_ns, (d / "history.csv").read_text())
        for d in sorted((out / "runs").iterdir())
    }


@pytest.fixture(scope="module")
def rq3_dir(tmp_path_factory: pytest.TempPathFactory) -> Path:
    out = tmp_path_factory.mktemp("rq3") / "rq3"
    run_campaign("rq3", TEST, out, progress=False)
    return out


def test_cli_lists_every_campaign(capsys: pytest.CaptureFixture, tmp_path: Path) -> None:
    assert tuple(CAMPAIGNS) == CAMPAIGN_NAMES
    assert set(SCALES) == set(SCALE_NAMES)
    assert CAMPAIGN_FIDELITY == specs.CAMPAIGN_FIDELITY == "2d-vsr-sim"
    code, _, err = _cli(capsys, "rq9", "--out", str(tmp_path / "x"))
    assert code == 2 and "invalid choice: 'rq9'" in err
    assert all(name in err for name in CAMPAIGNS)
    with pytest.raises(VsrInputError, match="allowed are static, rq1, rq1-worm"):
        run_campaign("rq9", TEST, tmp_path / "y")


def test_runs_from_must_be_a_campaign(capsys: pytest.CaptureFixture, tmp_path: Path) -> None:
    (tmp_path / "plain").mkdir()
    code, stdout, err = _cli(
        capsys,
        "rq1",
        "--scale",
        "test",
        "--out",
        str(tmp_path / "o"),
        "--runs-from",
        str(tmp_path / "plain"),
    )
    assert code == 2 and stdout == "" and err.count("\n") == 1
    assert "is not a campaign directory" in err
    assert not (tmp_path / "o").exists()  # refused before anything was written


def test_static_campaign_outputs_and_resume(tmp_path: Path) -> None:
    from vsr_controller_pkg.static import run_static
    from vsr_evolution_pkg.experiments.static import STATIC_SCALES

    out = tmp_path / "static"
    summary = run_campaign("static", TEST, out, progress=False)
    budget = STATIC_SCALES["test"]
    units = len(budget.input_sizes) * len(budget.layer_counts)
    assert (summary["runs"], summary["ran"], summary["skipped"]) == (units, units, 0)
    assert summary["figures"] == ["fig4.png", "fig5.png"]
    assert _png(out / "fig4.png") and _png(out / "fig5.png")
    rows = read_rows(out / "results.csv")
    assert list(rows[0]) == ["n_input", "n_layers", "scope", "criterion", "rate", "net", "e"]
    assert len(rows) == units * 3 * 5 * budget.rates * budget.nets
    # The same rows as one `vsr static` run of the same budget, under the campaign's profile
    # (2D-VSR-Sim's by default), which differs from the paper's text.
    import numpy as np

    from vsr_sim_pkg.fidelity import fidelity

    def static_rows(profile: str) -> list[float]:
        ref = run_static(
            budget.nets,
            input_sizes=budget.input_sizes,
            layer_counts=budget.layer_counts,
            rates=np.linspace(0, 0.75, budget.rates),
            **fidelity(profile).network_options(),
        )
        return [r.e for r in ref]

    assert summary["fidelity"] == "2d-vsr-sim"
    assert [float(r["e"]) for r in rows] == static_rows("2d-vsr-sim") != static_rows("described")
    with pytest.raises(VsrInputError, match="fidelity '2d-vsr-sim'"):
        run_campaign("static", TEST, out, progress=False, fidelity="described")
    stats = read_rows(out / "stats.csv")
    # per topology x scope x rho > 0: 4 criteria vs random
    assert len(stats) == units * 3 * (budget.rates - 1) * 4
    assert {s["metric"] for s in stats} == {"e"} and "random" not in {s["variant"] for s in stats}
    before = (out / "results.csv").read_text(), (out / "stats.csv").read_text()
    again = run_campaign("static", TEST, out, progress=False)
    assert (again["ran"], again["skipped"]) == (0, units)
    assert ((out / "results.csv").read_text(), (out / "stats.csv").read_text()) == before


def test_rq1_worm_reuses_rq1(capsys: pytest.CaptureFixture, tmp_path: Path) -> None:
    scale = replace(TEST, criteria=("weight",))
    run_campaign("rq1", scale, tmp_path / "rq1", progress=False)
    source = _evolution_stamps(tmp_path / "rq1")
    out = tmp_path / "worm"
    summary = run_campaign("rq1-worm", scale, out, progress=False, runs_from=[tmp_path / "rq1"])
    n = 2 * scale.seeds  # baseline + weight:0.5, per morphology
    assert (summary["runs"], summary["reused"], summary["evolved"]) == (2 * n, n, n)
    assert summary["figures"] == ["rq1-worm.png"] and _png(out / "rq1-worm.png")
    rows = read_rows(out / "results.csv")
    assert [r["morphology"] for r in rows] == ["biped-4x3"] * n + ["worm-5x2"] * n
    assert {r["architecture"] for r in rows} == {"centralized"}
    # The reused biped runs are rq1's, untouched: same checkpoint (mtime kept) and history.
    now = _evolution_stamps(out)
    assert {k: now[k] for k in source} == source
    rq1_rows = {r["run_id"]: r for r in read_rows(tmp_path / "rq1" / "results.csv")}
    for r in rows[:n]:
        assert r["best"] == rq1_rows[r["run_id"]]["best"]
    assert [(s["group"], s["variant"]) for s in read_rows(out / "stats.csv")] == [
        ("biped-4x3/centralized/l0", "weight:0.5"),
        ("worm-5x2/centralized/l0", "weight:0.5"),
    ]


def test_rq3_outputs(rq3_dir: Path) -> None:
    rows = read_rows(rq3_dir / "results.csv")
    per_arm = 3 * TEST.seeds  # baseline, weight:0.5, random:0.5
    assert [r["fitness"] for r in rows] == ["post-pruning"] * per_arm + ["life-long"] * per_arm
    assert {r["layers"] for r in rows} == {"1"}
    assert all(
        r["run_id"].endswith(f".life.s{r['seed_index']}") == (r["fitness"] == "life-long")
        for r in rows
    )
    for r in rows:
        assert float(r["reassess_vx_pre"]) == float(r["reassess_vx_pre"])  # finite, not NaN
        assert r["vx_terrains"] != ""
        assert (r["vx_post"] == "") == (r["criterion"] == "none")
    config = (rq3_dir / "runs" / rows[-1]["run_id"] / "config.yaml").read_text()
    assert f"t-start: {TEST.t_prune_s / 4}" in config  # life-long t_i = t_p / 4 (paper: 5 s)
    stats = read_rows(rq3_dir / "stats.csv")
    assert [(s["metric"], s["group"]) for s in stats][:4] == [
        ("best", "biped-4x3/centralized/l1")
    ] * 2 + [("best", "biped-4x3/centralized/l1/life-long")] * 2
    assert len(stats) == 8
    for name in ("fig11.png", "fig12.png", "fig13.png"):
        assert _png(rq3_dir / name), name
    summary = (rq3_dir / "stats-summary.txt").read_text().splitlines()
    assert len(summary) == 3 and summary[1].startswith("best: ")


def test_behaviour_reuses_rq3_and_resumes(
    capsys: pytest.CaptureFixture, rq3_dir: Path, tmp_path: Path
) -> None:
    source = _evolution_stamps(rq3_dir)
    out = tmp_path / "behaviour"
    code, stdout, _ = _cli(
        capsys,
        "behaviour",
        "--scale",
        "test",
        "--out",
        str(out),
        "--runs-from",
        str(rq3_dir),
        "--quiet",
    )
    assert code == 0 and "12 reused from --runs-from" in stdout
    assert _evolution_stamps(out) == source  # no evolution happened
    rows = read_rows(out / "results.csv")
    assert len(rows) == 12
    for r in rows:
        assert (out / r["bag"] / "metadata.yaml").exists()
        assert r["vx_flat"] != "" and r["pca_shift"] != ""
    for fig in ("fig14", "fig15"):
        assert _png(out / f"{fig}.png")
        for name in ("features.csv", "pca.csv", "pca.png", "scatter.png"):
            assert (out / fig / name).exists(), (fig, name)
    pca = read_rows(out / "fig15" / "pca.csv")
    assert {p["window"] for p in pca} == {"0.25:1", "1:3"}  # t_p/4..t_p, t_p..t_f
    assert {p["run_id"] for p in pca} == {r["run_id"] for r in rows[6:]}
    assert {s["metric"] for s in read_rows(out / "stats.csv")} == {"pca_shift", "vx_flat"}
    before = (out / "results.csv").read_text()
    code, stdout, _ = _cli(
        capsys,
        "behaviour",
        "--scale",
        "test",
        "--out",
        str(out),
        "--json",
        "--runs-from",
        str(rq3_dir),
    )
    summary = json.loads(stdout)
    assert (summary["skipped"], summary["ran"], summary["reused"]) == (12, 0, 0)
    assert (out / "results.csv").read_text() == before


def test_mismatching_config_is_evolved_afresh(rq3_dir: Path, tmp_path: Path) -> None:
    """Another budget is another run: nothing is reused, everything evolves here, and the
    summary says why."""
    scale = replace(TEST, generations=2, criteria=("weight",), seeds=1)
    summary = run_campaign("rq3", scale, tmp_path / "rq3", progress=False, runs_from=[rq3_dir])
    assert (summary["reused"], summary["evolved"]) == (0, 4)
    assert summary["not_reused"] == {"absent": 0, "different": 4}
    rows = read_rows(tmp_path / "rq3" / "results.csv")
    assert {int(r["evaluations"]) for r in rows} == {3 * TEST.pop}


def test_rq3_resumes_an_unfinished_run(rq3_dir: Path, tmp_path: Path) -> None:
    """A run without result.json (killed during its re-assessments) is redone alone, to the
    same table."""
    import shutil

    out = tmp_path / "copy"
    shutil.copytree(rq3_dir, out)
    victim = next(p for p in (out / "runs").iterdir() if p.name.endswith(".life.s1"))
    (victim / "result.json").unlink()
    summary = run_campaign("rq3", TEST, out, progress=False)
    assert (summary["ran"], summary["skipped"]) == (1, 11)
    assert (out / "results.csv").read_text() == (rq3_dir / "results.csv").read_text()


def test_paper_sizes_of_the_new_campaigns() -> None:
    paper = SCALES["paper"]
    assert len(CAMPAIGNS["rq1-worm"].runs(paper)) == 780  # 390 worm + rq1's 390 biped
    assert sum(r.morphology == "worm-5x2" for r in CAMPAIGNS["rq1-worm"].runs(paper)) == 390
    assert len(CAMPAIGNS["rq3"].runs(paper)) == 260
    assert CAMPAIGNS["behaviour"].runs(paper) == CAMPAIGNS["rq3"].runs(paper)
    life = [r for r in CAMPAIGNS["rq3"].runs(paper) if r.fitness == "life-long"]
    assert len(life) == 130 and life[0].episode(paper).t_start_s == 5.0
    rq1_ids = {r.run_id for r in CAMPAIGNS["rq1"].runs(paper)}
    assert {
        r.run_id for r in CAMPAIGNS["rq3"].runs(paper) if r.fitness == "post-pruning"
    } <= rq1_ids
    assert SCALES["smoke"].t_life_start_s == SCALES["smoke"].duration_s / 12
    fig8 = SCALES["smoke-fig8"]  # post-pruning's Figure 8 at a laptop's budget: 50 runs
    assert len(CAMPAIGNS["post-pruning"].runs(fig8)) == 50
    assert (fig8.pop, fig8.duration_s, fig8.t_prune_s) == (12, 15.0, 5.0)


def test_campaign_json_says_what_ran(rq3_dir: Path, tmp_path: Path) -> None:
    """campaign.json's ``experiment`` is the campaign's own grid (rq3: one hidden layer, both
    fitness definitions), not the scale's rq1 grid; a record written before it resumes."""
    record = json.loads((rq3_dir / "campaign.json").read_text())
    assert record["scale"]["layers"] == [0]  # the scale's (rq1's) grid ...
    ran = {p.name.split(".")[2] for p in (rq3_dir / "runs").iterdir()}
    assert ran == {"l1"}  # ... is not what rq3 runs; its record says so
    assert record["experiment"] == {
        "runs": 12, "morphologies": ["biped-4x3"], "architectures": ["centralized"],
        "layers": [1], "variants": ["none", "random:0.5", "weight:0.5"],
        "fitness": ["life-long", "post-pruning"], "seeds": 2, "reassess": ["terrains", "phases"],
    }  # fmt: skip
    import shutil

    old = tmp_path / "old"
    shutil.copytree(rq3_dir, old)
    del record["experiment"]
    (old / "campaign.json").write_text(json.dumps(record))
    summary = run_campaign("rq3", TEST, old, progress=False)
    assert (summary["skipped"], summary["ran"]) == (12, 0)
    assert "experiment" in json.loads((old / "campaign.json").read_text())


def test_static_campaign_json_names_its_networks(tmp_path: Path) -> None:
    run_campaign("static", TEST, tmp_path / "s", progress=False)
    record = json.loads((tmp_path / "s" / "campaign.json").read_text())
    assert record["experiment"] == {
        "topologies": 2, "n_input": [10], "n_layers": [0, 1], "nets": 2,
        "rates": [0.0, 0.375, 0.75], "seed": 0,
    }  # fmt: skip
    rates = {float(r["rate"]) for r in read_rows(tmp_path / "s" / "results.csv")}
    assert rates == set(record["experiment"]["rates"])


@pytest.mark.parametrize("name", ["rq1", "static", "rq3"])
def test_smoke_fig8_is_post_prunings_alone(name: str, tmp_path: Path) -> None:
    with pytest.raises(VsrInputError, match=f"campaign '{name}' does not run at scale "
                       "'smoke-fig8': allowed are paper, smoke, test"):  # fmt: skip
        run_campaign(name, "smoke-fig8", tmp_path / "x", progress=False)
    assert not (tmp_path / "x").exists()


def test_runs_from_says_why_nothing_was_reused(
    capsys: pytest.CaptureFixture, rq3_dir: Path, tmp_path: Path
) -> None:
    """rq1 at the test scale runs n_layers 0 and rq3 n_layers 1: none of rq3's runs is there."""
    rq1 = tmp_path / "rq1"
    run_campaign("rq1", replace(TEST, criteria=("weight",), seeds=1), rq1, progress=False)
    code, stdout, _ = _cli(capsys, "rq3", "--scale", "test", "--out", str(tmp_path / "rq3"),
                           "--runs-from", str(rq1), "--quiet")  # fmt: skip
    assert code == 0
    assert ("(0 already done, 0 reused from --runs-from; evolved here: 12 in none of them, 0 "
            "there with another configuration (budget, scale or profile))") in stdout  # fmt: skip
