"""Every command block of the README runs as written (with its budgets cut to seconds).

Each ```bash and ```python block of README.md runs in order, in one throw-away copy of the
repository that shares this checkout's ``.venv`` (as after the set-up command), with
``.venv/bin`` first on ``PATH`` (as after ``. .venv/bin/activate``). An HTML comment on the line
before a block, ``<!-- test: {JSON} -->``, says how to run it in a test: ``sub`` (pairs of text
to replace; each must occur in the block, so the marker cannot go stale), ``timeout`` (s), or
``skip`` (the reason it cannot run here). A block that fails fails the test with its output.
"""

from __future__ import annotations

import contextlib
import json
import os
import re
import shutil
import signal
import subprocess
import sys
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import pytest
from rosgraph import release_domain, reserve_domain

ROOT = Path(__file__).resolve().parents[1]
README = ROOT / "README.md"
pytestmark = pytest.mark.slow
#: An optional marker line, then a fenced block: its language and its text.
FENCE = re.compile(
    r"^(?:<!-- test: (?P<marker>\{[^\n]*\}) -->\n)?"
    r"```(?P<lang>\w*)\n(?P<body>.*?)^```$",
    re.M | re.S,
)


@dataclass
class Block:
    """One command block: where it is, its language, its text and its test marker."""

    line: int
    lang: str
    text: str
    marker: dict[str, Any] = field(default_factory=dict)

    def runnable_text(self) -> str:
        text = self.text
        for old, new in self.marker.get("sub", []):
            assert old in text, f"README line {self.line}: marker sub {old!r} is not in the block"
            text = text.replace(old, new)
        return text


def readme_blocks(text: str) -> list[Block]:
    """The bash and python blocks of ``text`` (README markdown), in order."""
    blocks = []
    for m in FENCE.finditer(text):
        if m.group("lang") not in ("bash", "python"):
            continue
        line = text.count("\n", 0, m.start("body"))
        marker = json.loads(m.group("marker")) if m.group("marker") else {}
        blocks.append(Block(line, m.group("lang"), m.group("body"), marker))
    return blocks


def test_the_parser_sees_markers_and_languages() -> None:
    text = ('intro\n<!-- test: {"sub": [["--gens 9", "--gens 1"]]} -->\n```bash\nvsr evolve '
            '--gens 9\n```\n\n```\ntree\n```\n```python\nprint(1)\n```\n')  # fmt: skip
    blocks = readme_blocks(text)
    assert [(b.lang, b.line) for b in blocks] == [("bash", 3), ("python", 10)]
    assert blocks[0].runnable_text() == "vsr evolve --gens 1\n"
    stale = Block(1, "bash", "vsr evolve --gens 2\n", {"sub": [["--gens 9", "--gens 1"]]})
    with pytest.raises(AssertionError, match="not in the block"):
        stale.runnable_text()


BLOCKS = readme_blocks(README.read_text())


def test_the_readme_has_blocks_and_every_marker_is_known() -> None:
    assert len(BLOCKS) >= 8
    for block in BLOCKS:
        assert set(block.marker) <= {"sub", "timeout", "skip"}, block.line
        block.runnable_text()  # every sub still matches


@pytest.fixture(scope="module")
def workdir(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """A copy of the repository's files (tracked and new), sharing this checkout's .venv."""
    if not (ROOT / ".venv" / "bin" / "vsr").exists():
        pytest.skip("needs the set-up environment (.venv)")
    dest = tmp_path_factory.mktemp("readme") / "repo"
    names = subprocess.run(
        ["git", "ls-files", "--cached", "--others", "--exclude-standard"],
        cwd=ROOT,
        capture_output=True,
        text=True,
        check=True,
    ).stdout.split()
    for name in names:
        src, dst = ROOT / name, dest / name
        if not src.exists() and not src.is_symlink():
            continue  # deleted in the working tree
        dst.parent.mkdir(parents=True, exist_ok=True)
        if src.is_symlink():
            os.symlink(os.readlink(src), dst)
        else:
            shutil.copy2(src, dst)
    os.symlink(ROOT / ".venv", dest / ".venv")
    return dest


def _environment(workdir: Path) -> dict[str, str]:
    env = {k: v for k, v in os.environ.items() if not k.startswith(("PYTEST", "VIRTUAL_ENV"))}
    venv = workdir / ".venv"
    env |= {"PATH": f"{venv / 'bin'}{os.pathsep}{env.get('PATH', '')}", "VIRTUAL_ENV": str(venv),
            "MPLBACKEND": "Agg", "PYTHONUNBUFFERED": "1"}  # fmt: skip
    return env


@pytest.mark.parametrize("block", BLOCKS, ids=[f"line{b.line}-{b.lang}" for b in BLOCKS])
def test_readme_block_runs(block: Block, workdir: Path) -> None:
    if "skip" in block.marker:
        pytest.skip(f"README line {block.line}: {block.marker['skip']}")
    # a ROS domain of this test's own (the README's example exports one: 7)
    domain = reserve_domain()
    text = block.runnable_text().replace("ROS_DOMAIN_ID=7", f"ROS_DOMAIN_ID={domain}")
    if block.lang == "bash":
        argv = ["bash", "-e", "-o", "pipefail", "-c", text]
    else:
        argv = [sys.executable, "-c", text]
    env = _environment(workdir) | {"ROS_DOMAIN_ID": str(domain)}
    # output to a file, not a pipe: a background process of the block (a node started with &)
    # keeps its output open after the block ends, and the block's end is what counts
    log_path = workdir / f".readme-block-{block.line}.log"
    with log_path.open("w") as log:
        proc = subprocess.Popen(argv, cwd=workdir, env=env, text=True, stdout=log,
                                stderr=subprocess.STDOUT, start_new_session=True)  # fmt: skip
        timed_out = False
        try:
            proc.wait(timeout=block.marker.get("timeout", 600))
        except subprocess.TimeoutExpired:
            timed_out = True
            os.killpg(proc.pid, signal.SIGKILL)
            proc.wait()
        finally:  # the block's background processes end with it
            with contextlib.suppress(ProcessLookupError):
                os.killpg(proc.pid, signal.SIGTERM)
            release_domain(domain)
    output = log_path.read_text(errors="replace")
    assert not timed_out, f"README line {block.line}: timed out\n{output[-4000:]}"
    assert proc.returncode == 0, f"README line {block.line} failed:\n{output[-6000:]}"
