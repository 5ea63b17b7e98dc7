"""Bad input and damaged files, as a careless user and an attacker would give them: every case is
refused up front in one line with exit 2 (no traceback, no long wait), sizes beyond the machine
are refused with the estimate and the limit, and no command clobbers a directory it did not write.

The fixed cases are the ones found by fuzzing the CLI by hand; the hypothesis tests generate
more of each kind (flags with random values, genome and config files of random bytes and
structures, recordings cut and flipped at random).
"""

from __future__ import annotations

import json
import time
from pathlib import Path

import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from vsr_evolution_pkg.cli import main
from vsr_sim_pkg import limits

#: A case may take this long at most (the check comes before any work).
UP_FRONT_S = 30.0


def _refused(capsys: pytest.CaptureFixture, argv: list[str], *words: str) -> str:
    """Run ``vsr argv``: exit 2, one ``vsr…: error:`` line naming ``words``, quickly."""
    start = time.monotonic()
    try:
        code = main(argv)
    except SystemExit as exc:  # argparse's usage errors
        code = exc.code
    elapsed = time.monotonic() - start
    _, err = capsys.readouterr()
    lines = err.strip().splitlines()
    assert code == 2, (argv, code, err)
    assert len(lines) == 1 and ": error: " in lines[0], (argv, err)
    assert "Traceback" not in err
    for word in words:
        assert word in err, (argv, word, err)
    assert elapsed < UP_FRONT_S, (argv, elapsed)
    return lines[0]


@pytest.fixture
def files(tmp_path: Path) -> Path:
    """Damaged and odd input files, one of each kind the fuzzing found."""
    (tmp_path / "binary.json").write_bytes(bytes(range(256)) * 4)
    (tmp_path / "latin1.json").write_bytes('{"theta": "é"}'.encode("latin-1"))
    (tmp_path / "deep.json").write_text("[" * 100_000 + "]" * 100_000)
    (tmp_path / "deep.yaml").write_text("[" * 100_000 + "]" * 100_000)
    (tmp_path / "binary.yaml").write_bytes(bytes(range(256)) * 4)
    (tmp_path / "list.yaml").write_text("- 1\n- 2\n")
    (tmp_path / "empty.npz").write_bytes(b"")
    (tmp_path / "garbage.npz").write_bytes(b"PK\x03\x04garbage")
    (tmp_path / "labels.csv").write_bytes(bytes(range(256)) * 4)
    (tmp_path / "afile").write_text("x")
    return tmp_path


SIZES = [
    (["simulate", "--controller", "centralized", "--layers", "100000"], "[0, 1024]"),
    (["info", "params", "--layers", "1000000000"], "[0, 1024]"),
    (["simulate", "--controller", "hetero-distributed", "--nc", "100000"], "[0, 1024]"),
    (["bench", "sim", "--batch", "100000000"], "TiB of memory"),
    (["evolve", "--pop", "1000000000", "--gens", "1", "--out", "{tmp}/o"], "TiB of memory"),
    (["static", "--nets", "1000000000", "--out", "{tmp}/s"], "TiB of memory"),
    (["simulate", "--ensemble", "1000000000", "--duration", "1"], "1..10000"),
    (["simulate", "--duration", "1e9"], "11.6 days"),
    (["bench", "ros", "--duration", "0"], "[0.0166667"),
    (["bench", "ros", "--duration", "nan"], "finite"),
]


@pytest.mark.parametrize("argv, words", SIZES, ids=[" ".join(a[:3]) for a, _ in SIZES])
def test_sizes_beyond_the_machine_are_refused_up_front(
    capsys: pytest.CaptureFixture, tmp_path: Path, argv: list[str], words: str
) -> None:
    _refused(capsys, [a.replace("{tmp}", str(tmp_path)) for a in argv], words)
    assert not (tmp_path / "o").exists() and not (tmp_path / "s" / "static.csv").exists()


def test_the_memory_limit_can_be_raised_and_lowered(
    capsys: pytest.CaptureFixture, monkeypatch: pytest.MonkeyPatch
) -> None:
    """--memory-limit replaces the machine's estimate: a batch of 48 fits 10G, not 1M."""
    monkeypatch.setenv(limits.MEMORY_ENV, "10G")  # restored after the test (the flag sets it)
    line = _refused(capsys, ["--memory-limit", "1M", "simulate", "--ensemble", "48",
                             "--duration", "0.1"], "VSR_MEMORY_LIMIT: 1M")  # fmt: skip
    assert "MiB of memory" in line
    assert main(["--memory-limit", "10G", "simulate", "--ensemble", "3", "--duration",
                 "0.1", "--json"]) == 0  # fmt: skip
    capsys.readouterr()
    _refused(capsys, ["--memory-limit", "lots", "info", "morphology"], "bad memory size")
    assert limits.parse_size("1.5K") == 1536 and limits.parse_size("64G") == 64 << 30


FILES = [
    (["simulate", "--controller", "centralized", "--genome", "{tmp}/binary.json"],
     "not UTF-8"),
    (["simulate", "--controller", "centralized", "--genome", "{tmp}/latin1.json"],
     "not UTF-8"),
    (["simulate", "--controller", "centralized", "--genome", "{tmp}/deep.json"],
     "nested too deeply"),
    (["evolve", "--config", "{tmp}/binary.yaml", "--out", "{tmp}/o"], "not UTF-8"),
    (["evolve", "--config", "{tmp}/deep.yaml", "--out", "{tmp}/o"], "nested too deeply"),
    (["evolve", "--config", "{tmp}/list.yaml", "--out", "{tmp}/o"], "mapping"),
    (["render", "{tmp}/empty.npz", "--out", "{tmp}/x.png"], "empty.npz"),
    (["render", "{tmp}/garbage.npz", "--out", "{tmp}/x.png"], "garbage.npz"),
    (["analyze", "{tmp}/empty.npz", "--out", "{tmp}/a", "--labels", "{tmp}/labels.csv"],
     "labels.csv"),
    (["simulate", "--duration", "0.1", "--record", "{tmp}/" + "x" * 300], "bytes long"),
    (["simulate", "--duration", "0.1", "--record", "/proc/vsr-bag"], "cannot create"),
    (["simulate", "--duration", "0.1", "--record", "{tmp}/empty.npz"], "exists already"),
    (["simulate", "--duration", "0.1", "--record", "{tmp}/no/such/run.npz"], "does not exist"),
    (["simulate", "--duration", "0.1", "--record", "/proc/run.npz"], "cannot create a file"),
    (["simulate", "--duration", "0.1", "--record", "{tmp}/" + "x" * 300 + ".npz"],
     "bytes long"),
    (["static", "--out", "{tmp}/afile", "--nets", "1"], "is a file"),
    (["episode", "--duration", "0.1", "--log-dir", "{tmp}/afile"], "is a file"),
    (["episode", "--duration", "0.1", "--record", "/proc/vsr-bag"], "cannot create"),
    (["episode", "--duration", "0.1", "--domain-id", "-1"], "[0, 232]"),
    (["episode", "--duration", "0.1", "--domain-id", "300"], "[0, 232]"),
    (["episode", "--duration", "0.1", "--substeps", "-1"], "2..64"),
    (["simulate", "--duration", "0.1", "--substeps", "1"], "2..64 (1 diverges"),
    (["demo", "--prune", "none", "--out", "{tmp}/d"], "use vsr simulate"),
]  # fmt: skip


@pytest.mark.parametrize("argv, words", FILES, ids=[" ".join(a[:4])[-40:] for a, _ in FILES])
def test_bad_files_and_paths_are_one_line_errors(
    capsys: pytest.CaptureFixture, files: Path, argv: list[str], words: str
) -> None:
    _refused(capsys, [a.replace("{tmp}", str(files)) for a in argv], words)


TIMES = [
    (["simulate", "--controller", "centralized", "--prune", "weight:0.5", "--t-prune", "80"],
     ["--t-prune 80 s is not before", "--duration 60 s", "would never happen"]),
    (["simulate", "--controller", "centralized", "--prune", "weight:0.5", "--duration", "10"],
     ["--t-prune 20 s is not before", "0 <= t_prune < 10", "default t_prune is 20 s",
      "--prune none"]),
    (["simulate", "--t-start", "100"], ["--t-start 100 s is not before", "0 <= t_start < 60"]),
    (["evolve", "--pop", "4", "--gens", "1", "--duration", "3", "--t-start", "3", "--out",
      "{tmp}/o"], ["--t-start 3 s"]),
    (["evolve", "--pop", "4", "--gens", "1", "--duration", "3", "--t-start", "1", "--prune",
      "weight:0.5", "--out", "{tmp}/o"], ["--t-prune 20 s is not before"]),
    (["campaign", "rq1", "--out", "{tmp}/o"], ["required", "--scale"]),
]  # fmt: skip


@pytest.mark.parametrize("argv, words", TIMES, ids=[" ".join(a[:3]) for a, _ in TIMES])
def test_times_that_measure_or_prune_nothing_and_a_missing_scale_are_refused(
    capsys: pytest.CaptureFixture, tmp_path: Path, argv: list[str], words: list[str]
) -> None:
    """A pruning after the episode's end, a v_x window after it, and a campaign without its
    scale (even smoke is hundreds of runs) are refused before any work."""
    _refused(capsys, [a.replace("{tmp}", str(tmp_path)) for a in argv], *words)
    assert not (tmp_path / "o").exists()


def test_the_default_t_start_falls_back_to_the_whole_episode(
    capsys: pytest.CaptureFixture,
) -> None:
    """Without --t-start, a 10 s episode (the default t_i is 20 s) reports v_x over all of it."""
    assert main(["simulate", "--duration", "10", "--json"]) == 0
    assert json.loads(capsys.readouterr().out)["vx_window"][0] == 0.0


def test_a_bad_ros_domain_in_the_environment(
    capsys: pytest.CaptureFixture, monkeypatch: pytest.MonkeyPatch
) -> None:
    monkeypatch.setenv("ROS_DOMAIN_ID", "abc")
    _refused(capsys, ["episode", "--duration", "0.1"], "ROS_DOMAIN_ID", "'abc'")


@pytest.mark.ros
@pytest.mark.parametrize(
    "argv, words",
    [
        (["ros", "service", "call", ""], "starts with '/'"),
        (["ros", "service", "call", "/a b"], "bad service name"),
        (["ros", "topic", "echo", "/x/", "--count", "1"], "bad topic name"),
        (["ros", "param", "get", "/bad name", "x"], "bad node name"),
    ],
)
def test_bad_ros_names_are_refused_without_waiting(ros_domain: int, argv, words) -> None:
    import os
    import subprocess
    import sys

    pytest.importorskip("rclpy")
    vsr = Path(sys.executable).parent / "vsr"
    env = dict(os.environ, ROS_DOMAIN_ID=str(ros_domain))
    proc = subprocess.run([str(vsr), *argv], capture_output=True, text=True, env=env,
                          timeout=UP_FRONT_S)  # fmt: skip
    assert proc.returncode == 2, proc.stderr
    lines = proc.stderr.strip().splitlines()
    assert len(lines) == 1 and words in lines[0], proc.stderr


# ------------------------------------------------------------------------------ never clobber

CLOBBER = [
    ["evolve", "--morphology", "worm-3x1", "--pop", "4", "--gens", "0", "--duration", "0.5",
     "--t-start", "0", "--terrain", "flat"],
    ["evolve", "--morphology", "worm-3x1", "--pop", "4", "--gens", "0", "--duration", "0.5",
     "--t-start", "0", "--terrain", "flat", "--resume"],
    ["static", "--nets", "1"],
    ["analyze", "{bag}", "--windows", "0:0.5"],
    ["campaign", "rq1", "--scale", "test"],
]  # fmt: skip


@pytest.fixture(scope="module")
def small_recording(tmp_path_factory: pytest.TempPathFactory) -> Path:
    path = tmp_path_factory.mktemp("rec") / "run.npz"
    assert main(["simulate", "--duration", "1", "--record", str(path)]) == 0
    return path


@pytest.mark.parametrize("argv", CLOBBER, ids=lambda a: " ".join(a[:2] + a[-1:]))
def test_a_directory_vsr_did_not_write_is_refused_unless_forced(
    capsys: pytest.CaptureFixture, tmp_path: Path, small_recording: Path, argv: list[str]
) -> None:
    out = tmp_path / "theirs"
    out.mkdir()
    (out / "results.csv").write_text("someone else's\n")
    argv = [a.replace("{bag}", str(small_recording)) for a in argv] + ["--out", str(out)]
    if argv[0] == "campaign":  # the campaign's refusal is all this needs: stop before it runs
        _refused(capsys, argv, "did not write", "--force")
        assert (out / "results.csv").read_text() == "someone else's\n"
        return
    _refused(capsys, argv, "did not write", "--force")
    assert sorted(p.name for p in out.iterdir()) == ["results.csv"]
    assert main([*argv, "--force"]) == 0
    capsys.readouterr()
    assert (out / ".vsr-output").is_file()
    if argv[0] != "static":  # static.csv is static's own output: it is rewritten
        assert (out / "results.csv").read_text() == "someone else's\n"


def test_its_own_directory_is_taken_again(capsys: pytest.CaptureFixture, tmp_path: Path) -> None:
    """A directory vsr wrote carries its mark: the same command resumes there without --force."""
    out = tmp_path / "static"
    assert main(["static", "--nets", "1", "--out", str(out)]) == 0
    assert main(["static", "--nets", "1", "--out", str(out)]) == 0
    capsys.readouterr()


# ------------------------------------------------------------------------------ fuzzing

_FLAGS = ["--duration", "--layers", "--nc", "--terrain", "--morphology", "--sensors",
          "--controller", "--prune", "--t-prune", "--t-start", "--seed", "--genome",
          "--substeps", "--signal-update"]  # fmt: skip
_TEXT = st.one_of(
    st.text(st.characters(blacklist_categories=("Cs",), blacklist_characters="\x00"),
            max_size=12),
    st.sampled_from(["nan", "-inf", "1e400", "-1", "0", "1e9", "0x10", "", " ", "::", "a:b:c",
                     "weight:2", "sinusoid:1:2:3", "hilly-0-0-0", "worm-0x0", "random:-1"]),
)  # fmt: skip


@settings(
    max_examples=60,
    derandomize=True,
    database=None,
    suppress_health_check=[HealthCheck.function_scoped_fixture],
)  # capsys: read each time
@given(pairs=st.lists(st.tuples(st.sampled_from(_FLAGS), _TEXT), min_size=1, max_size=4))
def test_fuzzed_simulate_flags_run_or_are_refused_in_one_line(pairs, capsys) -> None:
    """Random values for the episode flags: exit 0 (a valid episode; kept short by the last
    --duration) or exit 2 with one error line; never a traceback, never another exit code."""
    argv = ["simulate", *[x for pair in pairs for x in pair], "--duration", "0.05", "--json"]
    try:
        code = main(argv)
    except SystemExit as exc:  # argparse's usage errors
        code = exc.code
    _, err = capsys.readouterr()
    assert "Traceback" not in err
    assert code in (0, 2), (argv, code, err)
    if code == 2:
        assert len(err.strip().splitlines()) == 1, (argv, err)


_JSON = st.recursive(
    st.none() | st.booleans() | st.integers() | st.floats() | st.text(max_size=8),
    lambda inner: st.lists(inner, max_size=4) | st.dictionaries(st.text(max_size=8), inner,
                                                                max_size=4),
    max_leaves=20,
)  # fmt: skip


@settings(max_examples=60, derandomize=True, database=None)
@given(data=st.one_of(
    _JSON,
    st.fixed_dictionaries({"format": st.just("vsr-genome"), "architecture": _JSON,
                           "morphology": _JSON, "sensors": _JSON, "layers": _JSON,
                           "theta": _JSON, "pruning": _JSON}),
))  # fmt: skip
def test_fuzzed_genome_files_are_refused_in_one_line(tmp_path_factory, data) -> None:
    from vsr_controller_pkg.genome import load_genome
    from vsr_sim_pkg.errors import VsrInputError

    path = tmp_path_factory.mktemp("genome") / "g.json"
    path.write_text(json.dumps(data))
    with pytest.raises(VsrInputError) as err:
        load_genome(path)
    assert "\n" not in str(err.value) and "g.json" in str(err.value)


@settings(max_examples=40, derandomize=True, database=None)
@given(data=_JSON)
def test_fuzzed_run_configs_are_refused_or_read(tmp_path_factory, data) -> None:
    import yaml

    from vsr_evolution_pkg.evolution.settings import read_settings
    from vsr_sim_pkg.errors import VsrInputError

    path = tmp_path_factory.mktemp("config") / "config.yaml"
    path.write_text(yaml.safe_dump(data))
    try:
        read_settings(path)
    except VsrInputError as exc:
        assert "\n" not in str(exc)


@settings(max_examples=40, derandomize=True, database=None)
@given(cut=st.floats(0, 1), flips=st.lists(st.tuples(st.floats(0, 1, exclude_max=True),
                                                     st.integers(0, 7)), max_size=3))  # fmt: skip
def test_fuzzed_recordings_are_read_or_refused_in_one_line(
    small_recording: Path, tmp_path_factory, cut: float, flips
) -> None:
    """A .npz recording cut and bit-flipped at random: read, or one VsrInputError naming it."""
    from vsr_sim_pkg.errors import VsrInputError
    from vsr_sim_pkg.recording import Recording

    data = bytearray(small_recording.read_bytes())
    data = data[: max(0, int(len(data) * cut))] if cut < 1 else data
    for where, bit in flips:
        if data:
            data[int(where * len(data))] ^= 1 << bit
    path = tmp_path_factory.mktemp("npz") / "damaged.npz"
    path.write_bytes(bytes(data))
    try:
        rec = Recording.load(path)
    except VsrInputError as exc:
        assert "\n" not in str(exc) and "damaged.npz" in str(exc)
    else:  # what reads is a consistent recording (the reader checks every shape)
        assert rec.corners.shape[:2] == (rec.n_steps, rec.morphology.n_voxels)
        assert rec.readings.shape[0] == rec.actuation.shape[0] == rec.n_steps


@pytest.mark.ros
@pytest.mark.parametrize(
    "ros_args, words",
    [
        (["-p"], "bad --ros-args"),
        (["-p", "duration:=abc"], "duration"),
        (["-p", "duration:=.nan"], "duration"),
        (["-p", "mode:=fast"], "lockstep, realtime"),
        (["-p", "morphology:=foo", "-p", "autostart:=true"], "unknown morphology 'foo'"),
    ],
)
def test_a_node_refuses_bad_arguments_at_start(ros_domain: int, ros_args, words) -> None:
    """Malformed --ros-args or a bad parameter: the node exits 2 with its reason, at once."""
    import os
    import subprocess
    import sys

    pytest.importorskip("rclpy")
    vsr = Path(sys.executable).parent / "vsr"
    env = dict(os.environ, ROS_DOMAIN_ID=str(ros_domain))
    proc = subprocess.run([str(vsr), "ros", "run", "vsr_sim_pkg", "sim_node", "--ros-args",
                           *ros_args], capture_output=True, text=True, env=env,
                          timeout=60)  # fmt: skip
    assert proc.returncode == 2, proc.stderr
    assert "Traceback" not in proc.stderr
    errors = [line for line in proc.stderr.splitlines() if "sim_node: error:" in line]
    assert len(errors) == 1 and words in errors[0], proc.stderr
    if ros_args == ["-p"]:  # one line: rcl's own "Failed to parse global arguments" is dropped
        assert proc.stderr.strip().splitlines() == errors, proc.stderr
