"""``vsr analyze``: outputs, labels and the criterion × ρ scatter, bad input, truncated bags."""

from __future__ import annotations

import csv
import json
import shutil
from pathlib import Path

import pytest

from vsr_evolution_pkg.analysis.behaviour import FEATURE_NAMES
from vsr_evolution_pkg.cli import main

RUN = ["--controller", "sinusoid:2:-1", "--duration", "7"]


@pytest.fixture(scope="module")
def bags(tmp_path_factory: pytest.TempPathFactory) -> list[Path]:
    """Three short bags (two gaits; the third a copy of the first, as a repeated run)."""
    root = tmp_path_factory.mktemp("analyze")
    paths = [root / "a", root / "b"]
    assert main(["simulate", *RUN, "--record", str(paths[0])]) == 0
    assert main(["simulate", "--controller", "sinusoid:1:-0.5", "--duration", "7",
                 "--record", str(paths[1])]) == 0  # fmt: skip
    shutil.copytree(paths[0], root / "c")
    return [*paths, root / "c"]


def _error(capsys: pytest.CaptureFixture, argv: list[str]) -> str:
    assert main(argv) == 2
    err = capsys.readouterr().err
    assert len(err.strip().splitlines()) == 1 and err.startswith("vsr: error: "), err
    assert "Traceback" not in err
    return err


def test_help_lists_analyze(capsys: pytest.CaptureFixture) -> None:
    with pytest.raises(SystemExit) as exc:
        main(["analyze", "--help"])
    assert exc.value.code == 0
    out = capsys.readouterr().out
    assert "--windows" in out and "--labels" in out


def test_json_summary_and_files(
    bags: list[Path], tmp_path: Path, capsys: pytest.CaptureFixture
) -> None:
    out = tmp_path / "out"
    argv = ["analyze", *map(str, bags[:2]), "--out", str(out), "--windows", "1:3,3:6", "--json"]
    assert main(argv) == 0
    summary = json.loads(capsys.readouterr().out)
    assert summary["rows"] == 4 and summary["windows"] == ["1:3", "3:6"]
    assert len(summary["explained_variance_ratio"]) == 2
    assert summary["files"]["scatter_png"] is None  # no labels
    with open(out / "features.csv", newline="") as f:
        rows = list(csv.DictReader(f))
    assert [(r["source"], r["window"]) for r in rows] == [
        (str(bags[0]), "1:3"), (str(bags[0]), "3:6"), (str(bags[1]), "1:3"), (str(bags[1]), "3:6")
    ]  # fmt: skip
    assert list(rows[0]) == ["source", "window", "t0", "t1", "vx", *FEATURE_NAMES]
    assert (out / "pca.csv").is_file() and (out / "pca.png").stat().st_size > 0
    # Without --json: a readable line and the paths.
    assert main(argv[:-1]) == 0
    text = capsys.readouterr().out
    assert "4 rows" in text and str(out / "pca.png") in text


@pytest.mark.parametrize("kind", ["csv", "json"])
def test_labels_give_the_criterion_rate_scatter(
    bags: list[Path], tmp_path: Path, kind: str, capsys: pytest.CaptureFixture
) -> None:
    a, b, c = map(str, bags)
    table = {a: {"criterion": "none", "rate": 0, "seed": 1},
             b: {"criterion": "weight", "rate": 0.25, "seed": 1},
             c: {"criterion": "random", "rate": 0.5, "seed": 2}}  # fmt: skip
    labels = tmp_path / f"labels.{kind}"
    if kind == "json":
        labels.write_text(json.dumps(table))
    else:
        lines = ["source,criterion,rate,seed"]
        lines += [f"{s},{v['criterion']},{v['rate']},{v['seed']}" for s, v in table.items()]
        labels.write_text("\n".join(lines) + "\n")
    out = tmp_path / "out"
    assert main(["analyze", a, b, c, "--out", str(out), "--windows", "1:3,3:6",
                 "--labels", str(labels), "--json"]) == 0  # fmt: skip
    summary = json.loads(capsys.readouterr().out)
    assert Path(summary["files"]["scatter_png"]) == out / "scatter.png"
    assert (out / "scatter.png").stat().st_size > 0
    with open(out / "pca.csv", newline="") as f:
        rows = list(csv.DictReader(f))
    assert list(rows[0]) == ["source", "window", "pc1", "pc2", "vx", "criterion", "rate", "seed"]
    assert [r["criterion"] for r in rows] == ["none", "none", "weight", "weight", "random",
                                              "random"]  # fmt: skip
    assert float(rows[2]["rate"]) == 0.25
    # c is a copy of a: the same behaviour, the same point.
    for k in ("pc1", "pc2"):
        assert float(rows[0][k]) == pytest.approx(float(rows[4][k]), abs=1e-9)


def test_unknown_source(tmp_path: Path, capsys: pytest.CaptureFixture) -> None:
    missing = tmp_path / "nothing-here"
    err = _error(capsys, ["analyze", str(missing), "--out", str(tmp_path / "o")])
    assert str(missing) in err


@pytest.mark.parametrize("windows", ["5-20", "20:5", "3:3", "-1:3", "a:b", "1:2:3", "1:2,,3:4",
                                     "1:2,1:2", "1:inf"])  # fmt: skip
def test_bad_windows(
    bags: list[Path], tmp_path: Path, capsys: pytest.CaptureFixture, windows: str
) -> None:
    err = _error(capsys, ["analyze", str(bags[0]), "--out", str(tmp_path / "o"),
                          f"--windows={windows}"])  # fmt: skip
    assert repr(windows) in err or windows.split(",")[0] in err
    assert not (tmp_path / "o" / "features.csv").exists()


def test_window_past_the_end(
    bags: list[Path], tmp_path: Path, capsys: pytest.CaptureFixture
) -> None:
    err = _error(capsys, ["analyze", str(bags[0]), "--out", str(tmp_path / "o")])  # 5:20,20:60
    assert str(bags[0]) in err and "5:20" in err and "7.0" in err and "s long" in err


def test_bad_labels(bags: list[Path], tmp_path: Path, capsys: pytest.CaptureFixture) -> None:
    labels = tmp_path / "labels.csv"
    labels.write_text("run,criterion\nx,weight\n")
    err = _error(capsys, ["analyze", str(bags[0]), "--out", str(tmp_path / "o"),
                          "--windows", "1:3", "--labels", str(labels)])  # fmt: skip
    assert "source" in err
    err = _error(capsys, ["analyze", str(bags[0]), "--out", str(tmp_path / "o"),
                          "--windows", "1:3", "--labels", str(tmp_path / "none.csv")])  # fmt: skip
    assert "none.csv" in err


@pytest.mark.parametrize(
    ("row", "words"),
    [("abc,0.5", "criterion 'abc'"), ("weight,abc", "rate 'abc'"), ("weight,1.5", "rate 1.5")],
)
def test_labels_the_scatter_reads_are_checked(
    bags: list[Path], tmp_path: Path, capsys: pytest.CaptureFixture, row: str, words: str
) -> None:
    """criterion and rate name the scatter's cells: a value outside the criteria or [0, 1] is
    refused naming it and its source; a source without a row is warned about."""
    a, b = map(str, bags[:2])
    labels = tmp_path / "labels.csv"
    labels.write_text(f"source,criterion,rate\n{a},{row}\n")
    err = _error(capsys, ["analyze", a, "--out", str(tmp_path / "o"), "--windows", "1:3",
                          "--labels", str(labels)])  # fmt: skip
    assert words in err and a in err and "allowed" in err
    labels.write_text(f"source,criterion,rate\n{a},weight,0.5\n")
    assert main(["analyze", a, b, "--out", str(tmp_path / "p"), "--windows", "1:3",
                 "--labels", str(labels)]) == 0  # fmt: skip
    err = capsys.readouterr().err
    assert err.startswith("vsr: warning: --labels has no row for ") and b in err, err


def test_truncated_bag_is_analysed_up_to_its_end(
    tmp_path: Path, capsys: pytest.CaptureFixture
) -> None:
    """A bag cut at 2/3 (a crash): the salvaged steps are analysed, a window past them is cut."""
    bag = tmp_path / "long"
    run = ["simulate", "--controller", "sinusoid:2:-1", "--duration", "21", "--record", str(bag)]
    assert main(run) == 0  # ~1.8 MB: one complete 1 MiB chunk
    capsys.readouterr()
    mcap = next(bag.glob("*.mcap"))
    data = mcap.read_bytes()
    mcap.write_bytes(data[: len(data) * 2 // 3])
    out = tmp_path / "out"
    argv = ["analyze", str(bag), "--out", str(out), "--windows", "1:3,3:18,19.9:20", "--json"]
    assert main(argv) == 0
    captured = capsys.readouterr()
    summary = json.loads(captured.out)
    assert summary["truncated"] == [str(bag)] and summary["rows"] == 2
    assert "readable steps" in captured.err and "cut to" in captured.err
    assert "19.9:20 s skipped" in captured.err
    with open(out / "features.csv", newline="") as f:
        rows = list(csv.DictReader(f))
    assert [r["window"] for r in rows] == ["1:3", "3:18"]
    assert 3.0 < float(rows[1]["t1"]) < 18.0
