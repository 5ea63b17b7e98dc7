"""The repository stands alone: every document it cites is in it, with the sections cited."""

from __future__ import annotations

import re
import subprocess
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
#: Design notes this project was planned with; they are not part of the repository.
OUTSIDE = ("SIMULATOR", "EXPERIMENTS", "INTERFACES", "ROS2-NOTES", "REFERENCE-ENSEMBLES",
           "LAYOUT", "STYLE")  # fmt: skip


def _tracked_texts() -> dict[str, str]:
    names = subprocess.run(["git", "ls-files"], cwd=ROOT, capture_output=True, text=True,
                           check=True).stdout.split()  # fmt: skip
    texts = {}
    for name in names:
        if name.endswith((".py", ".md", ".sh", ".yaml", ".toml", ".txt", ".cfg")) or name in (
            ".ci/run",
        ):
            texts[name] = (ROOT / name).read_text(errors="replace")
    return texts


TEXTS = _tracked_texts()


def test_no_document_outside_the_repository_is_cited() -> None:
    # NAME.md, and the names that cannot be anything else even without ".md"
    names = "|".join(OUTSIDE)
    pattern = re.compile(rf"(?<![\w/.-])(({names})\.md|ROS2-NOTES|REFERENCE-ENSEMBLES)")
    cited = {f"{name}: {m.group(0)}" for name, text in TEXTS.items()
             if name != "tests/test_docs.py" for m in pattern.finditer(text)}  # fmt: skip
    assert not cited, sorted(cited)


def test_every_cited_doc_and_section_exists() -> None:
    pattern = re.compile(r"docs/([\w-]+\.md)(?: §(\d+))?")
    missing = []
    for name, text in TEXTS.items():
        for m in pattern.finditer(text):
            doc = ROOT / "docs" / m.group(1)
            if not doc.exists():
                missing.append(f"{name}: {m.group(0)} (no such file)")
            elif m.group(2) and not re.search(rf"^#+ §{m.group(2)}\b", doc.read_text(), re.M):
                missing.append(f"{name}: {m.group(0)} (no section §{m.group(2)})")
    assert not missing, missing


def test_the_docs_index_lists_every_doc() -> None:
    index = (ROOT / "docs" / "README.md").read_text()
    for doc in sorted((ROOT / "docs").glob("*.md")):
        if doc.name != "README.md":
            assert doc.name in index, f"docs/README.md does not list {doc.name}"
