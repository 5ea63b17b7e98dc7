""".ci/run stops at the first failing gate: a lint failure fails CI before the suite runs.

``.ci/run`` is copied into a scratch tree whose set-up, ruff and suite are stubs that log their
calls, so the gate's own logic runs in a second, without the real set-up."""

from __future__ import annotations

import os
import shutil
import stat
import subprocess
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]


def _stub(path: Path, body: str) -> None:
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text("#!/usr/bin/env bash\n" + body + "\n")
    path.chmod(path.stat().st_mode | stat.S_IEXEC)


def _tree(tmp_path: Path, ruff_check: int, ruff_format: int) -> Path:
    (tmp_path / ".ci").mkdir()
    shutil.copy(ROOT / ".ci" / "run", tmp_path / ".ci" / "run")
    log = tmp_path / "calls.log"
    _stub(tmp_path / "scripts" / "setup.sh", f'echo setup >> "{log}"')
    _stub(tmp_path / "scripts" / "run-tests.sh", f'echo suite >> "{log}"')
    _stub(
        tmp_path / ".venv" / "bin" / "ruff",
        f'echo "ruff $1" >> "{log}"\n'
        f'if [ "$1" = check ]; then exit {ruff_check}; else exit {ruff_format}; fi',
    )
    return log


@pytest.mark.parametrize(
    ("ruff_check", "ruff_format", "calls", "ok"),
    [
        (0, 0, ["setup", "ruff check", "ruff format", "suite"], True),
        (1, 0, ["setup", "ruff check"], False),
        (0, 1, ["setup", "ruff check", "ruff format"], False),
    ],
)
def test_a_failing_lint_step_fails_ci_before_the_suite(
    tmp_path: Path, ruff_check: int, ruff_format: int, calls: list[str], ok: bool
) -> None:
    log = _tree(tmp_path, ruff_check, ruff_format)
    env = {**os.environ, "VSR_CI_LOAD": "0"}
    proc = subprocess.run(["bash", str(tmp_path / ".ci" / "run")], capture_output=True,
                          text=True, env=env, timeout=60)  # fmt: skip
    assert (proc.returncode == 0) is ok, proc.stdout + proc.stderr
    assert log.read_text().split("\n")[:-1] == calls
    assert ("ci: lint passed" in proc.stdout) is (ruff_check == ruff_format == 0)
