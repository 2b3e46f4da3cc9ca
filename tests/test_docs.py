"""Every ``python`` code block of the README and of docs/ runs, top to bottom, as a reader would paste it.

The blocks of one page share a namespace (a later block may use what an earlier one made) and run in
a temporary folder, so relative paths such as ``runs/...`` never touch the checkout.
"""

from __future__ import annotations

import os
import re
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[1]
PAGES = sorted([REPO / "README.md", *(REPO / "docs").rglob("*.md")])
BLOCK = re.compile(r"^```python\n(.*?)^```", re.S | re.M)


def _blocks(page: Path) -> list[str]:
    return BLOCK.findall(page.read_text())


@pytest.mark.parametrize("page", [p for p in PAGES if _blocks(p)], ids=lambda p: str(p.relative_to(REPO)))
def test_page_snippets_run(page, tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    monkeypatch.setenv("MPLBACKEND", "Agg")
    # snippets find the shared data as a user's script does, through LEARNHEUR_SHARED_DATA
    monkeypatch.setenv(
        "LEARNHEUR_SHARED_DATA", os.environ.get("LEARNHEUR_SHARED_DATA", str(REPO.parent / "shared" / "data"))
    )
    namespace: dict = {"__name__": "__snippet__"}
    for i, code in enumerate(_blocks(page)):
        try:
            exec(compile(code, f"{page.name}[block {i}]", "exec"), namespace)
        except Exception as exc:
            raise AssertionError(
                f"{page.relative_to(REPO)}, python block {i} fails: {exc!r}\n{code}"
            ) from exc


def test_readme_stays_short():
    assert len((REPO / "README.md").read_bytes()) < 12_000


def test_readme_links_resolve():
    text = (REPO / "README.md").read_text()
    for target in re.findall(r"\]\(([^)#]+)(?:#[^)]*)?\)", text):
        if "://" not in target:
            assert (REPO / target).exists(), f"README links to missing {target}"


def test_every_page_has_snippets_or_none_broken():
    # A page that shows ```py or ```Python blocks would escape the runner above.
    for page in PAGES:
        assert not re.search(r"^```(py|Python|python3)\s*$", page.read_text(), re.M), page
    assert os.path.exists(REPO / "docs" / "cli.md")
