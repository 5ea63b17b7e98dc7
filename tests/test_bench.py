"""``vsr bench``'s comparisons: ``--springs all``, and ``sim|evolve --baseline DIR`` (both
checkouts alternately, ratios of the medians).

The baseline here is a stand-in for an older checkout (its ``.venv/bin/vsr`` answers ``bench
TARGET --help`` without ``--threads`` and ``--json`` with fixed figures, and logs how it was
called); this side runs the real benchmark at its smallest.
"""

from __future__ import annotations

import json
import stat
import sys
from pathlib import Path

import pytest

from vsr_evolution_pkg.cli import main
from vsr_evolution_pkg.workflows.benchmarks import compare_with_baseline
from vsr_sim_pkg.errors import VsrInputError

FIGURES = {
    "sim": {"robot_steps_per_s": 1000.0, "single_episode_s": 50.0},
    "evolve": {"generation_s": 100.0, "projected_run_s": 41700.0},
}


def _old_checkout(root: Path, fail: bool = False) -> Path:
    """A checkout whose ``vsr bench`` predates ``--threads`` and ``--no-campaigns``."""
    vsr = root / ".venv" / "bin" / "vsr"
    vsr.parent.mkdir(parents=True)
    vsr.write_text(f"""#!{sys.executable}
import json, sys
argv = sys.argv[1:]
with open({str(root / "calls.jsonl")!r}, "a") as fh:
    fh.write(json.dumps(argv) + "\\n")
if "--help" in argv:
    print("usage: vsr bench TARGET [-h] [--batch BATCH] [--generations GENERATIONS] [--json]")
    sys.exit(0)
if {fail!r}:
    print("vsr: error: something broke", file=sys.stderr)
    sys.exit(3)
print(json.dumps({json.dumps(FIGURES)}[argv[1]]))
""")
    vsr.chmod(vsr.stat().st_mode | stat.S_IXUSR)
    return root


def _calls(root: Path) -> list[list[str]]:
    return [json.loads(line) for line in (root / "calls.jsonl").read_text().splitlines()]


@pytest.mark.parametrize("target, arguments, ours", [
    ("sim", ["--batch", "2", "--repeats", "1"], [["--threads", "2"]]),
    ("evolve", ["--generations", "1"], [["--threads", "2"], ["--no-campaigns"]]),
])  # fmt: skip
def test_both_sides_alternate_and_the_ratios_are_of_the_medians(
    tmp_path: Path, target: str, arguments: list[str], ours: list[list[str]]
) -> None:
    old = _old_checkout(tmp_path / "old")
    result = compare_with_baseline(old, 2, target, arguments, ours)
    runs = [c for c in _calls(old) if "--help" not in c]
    assert runs == [["bench", target, "--json", *arguments]] * 2  # no flag it lacks
    assert result["flags"] == {
        "baseline": arguments, "this": arguments + [a for o in ours for a in o]
    }  # fmt: skip
    for key, there in FIGURES[target].items():
        here = result[key]["this"]
        assert here > 0 and result[key]["baseline"] == there
        faster = here / there if key == "robot_steps_per_s" else there / here
        assert result[key]["speedup"] == pytest.approx(faster)
    # this side ran on two threads: how many cores the host gave them is measured (≤ 2)
    assert 0 < result["host_cores"] <= 2


def test_a_flag_the_baseline_knows_goes_to_both_sides(tmp_path: Path) -> None:
    old = _old_checkout(tmp_path / "old")
    result = compare_with_baseline(old, 1, "sim", ["--repeats", "1"],
                                   [["--batch", "2"], ["--threads", "2"]])  # fmt: skip
    assert result["flags"]["baseline"] == ["--repeats", "1", "--batch", "2"]
    assert _calls(old)[-1] == ["bench", "sim", "--json", "--repeats", "1", "--batch", "2"]


def test_the_side_that_runs_first_swaps_every_round(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    """ABBA: in four rounds each side runs first twice, so neither gains from its place."""
    import subprocess

    from vsr_evolution_pkg.workflows import benchmarks

    old = _old_checkout(tmp_path / "old")
    order: list[str] = []
    real_run = subprocess.run

    def run(command: list[str], **kwargs: object) -> subprocess.CompletedProcess:
        if "--help" in command:
            return real_run(command, **kwargs)
        side = "this" if command[0] == sys.executable else "baseline"
        order.append(side)
        figures = dict(FIGURES["sim"], robot_steps_per_s=2000.0 if side == "this" else 1000.0)
        return subprocess.CompletedProcess(command, 0, json.dumps(figures), "")

    monkeypatch.setattr(benchmarks.subprocess, "run", run)
    result = compare_with_baseline(old, 4, "sim", [], [])
    assert order == ["baseline", "this", "this", "baseline"] * 2
    assert result["robot_steps_per_s"]["speedup"] == pytest.approx(2.0)


def test_a_checkout_without_set_up_or_a_failing_one_is_named(tmp_path: Path) -> None:
    with pytest.raises(VsrInputError, match=r"has no set-up.*scripts/setup\.sh"):
        compare_with_baseline(tmp_path, 1, "sim", [], [])
    broken = _old_checkout(tmp_path / "broken", fail=True)
    with pytest.raises(VsrInputError, match=r"baseline's benchmark failed \(exit 3\).*broke"):
        compare_with_baseline(broken, 1, "evolve", ["--generations", "1"], [])


def test_springs_all_measures_each_model(capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["bench", "sim", "--batch", "2", "--repeats", "1", "--springs", "all"]) == 0
    text = capsys.readouterr().out
    assert (
        text.index("explicit springs:") < text.index("soft springs:") < text.index("dyn4j springs:")
    )
    assert "2 robots x 3601 steps" in text and "soft springs, " in text
    assert "the host gave" not in text  # one thread: nothing to say about the cores


def test_the_substeps_are_the_ones_asked_for(capsys: pytest.CaptureFixture[str]) -> None:
    args = ["bench", "sim", "--batch", "2", "--repeats", "1", "--springs", "dyn4j", "--json"]
    assert main([*args, "--substeps", "2"]) == 0
    result = json.loads(capsys.readouterr().out)
    assert (result["springs"], result["substeps"], result["bodies"]) == ("dyn4j", 2, "vertices")
    assert main([*args, "--substeps", "4", "--bodies", "squares"]) == 0
    result = json.loads(capsys.readouterr().out)
    assert (result["substeps"], result["bodies"]) == (4, "squares")
    assert main([*args, "--substeps", "0"]) == 2  # refused, with what is allowed
    assert "bad substeps 0: allowed is an integer 1..64" in capsys.readouterr().err


def test_host_cores_is_at_most_the_threads_and_printed_with_threads(
    capsys: pytest.CaptureFixture[str],
) -> None:
    from vsr_evolution_pkg.workflows.benchmarks import host_cores

    assert 0 < host_cores(3, iterations=2_000_000) <= 3
    assert main(["bench", "sim", "--batch", "2", "--repeats", "1", "--threads", "2"]) == 0
    assert "the host gave " in capsys.readouterr().out


def test_springs_all_against_a_baseline_gives_one_comparison_per_model(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    old = _old_checkout(tmp_path / "old")
    assert main(["bench", "sim", "--batch", "2", "--repeats", "1", "--springs", "all",
                 "--baseline", str(old), "--json"]) == 0  # fmt: skip
    result = json.loads(capsys.readouterr().out)
    assert list(result) == ["explicit", "soft", "dyn4j"]
    assert "--springs" not in result["explicit"]["flags"]["baseline"]
    assert result["soft"]["flags"]["baseline"][-2:] == ["--springs", "soft"]
    assert result["soft"]["robot_steps_per_s"]["baseline"] == 1000.0


def test_what_is_measured_goes_to_both_sides_or_the_comparison_fails(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    """--fidelity changes what a generation is: a baseline must run it too, not be compared
    against another profile (the stand-in, like a real old checkout, refuses flags it lacks)."""
    old = _old_checkout(tmp_path / "old", fail=True)
    assert main(["bench", "evolve", "--fidelity", "2d-vsr-sim", "--baseline", str(old)]) == 2
    assert "failed (exit 3)" in capsys.readouterr().err
    (call,) = [c for c in _calls(old) if "--help" not in c]
    assert call[-2:] == ["--fidelity", "2d-vsr-sim"]
