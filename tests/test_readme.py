"""The README's Python examples run as written."""

import re
from pathlib import Path

README = Path(__file__).resolve().parents[1] / "README.md"


def test_readme_python_examples_run(tmp_path, monkeypatch):
    blocks = re.findall(r"```python\n(.*?)```", README.read_text(encoding="utf-8"), flags=re.S)
    assert blocks, "README has no Python example"
    monkeypatch.chdir(tmp_path)
    for block in blocks:
        namespace: dict = {}
        exec(compile(block, str(README), "exec"), namespace)
        if "analysis" in namespace:
            assert namespace["analysis"].records, "the example found no action"
        else:  # the Working Memory example
            assert namespace["summary"].learned, "the example learned no action"
            assert namespace["G"].graph["actions"] == len(namespace["summary"].learned)
            assert namespace["G_then"].graph["revision"] == 10


def test_readme_opens_with_the_two_setup_commands():
    text = README.read_text(encoding="utf-8")
    first_block = re.search(r"```sh\n(.*?)```", text, flags=re.S).group(1).strip().splitlines()
    assert len(first_block) == 2
    assert first_block[0].endswith("knowledge demo")
    assert "pytest" in first_block[1]
    ci = (README.parent / ".ci" / "run").read_text(encoding="utf-8")
    assert first_block[1] in ci  # CI runs the README's test command


def test_every_link_of_the_readme_and_docs_resolves_inside_the_repository():
    """A clone is complete: relative links point at files of the repository, none outside it."""
    root = README.parent
    pages = [README, *sorted((root / "docs").glob("*.md"))]
    assert len(pages) >= 4
    checked = 0
    for page in pages:
        for target in re.findall(r"\]\(([^)\s]+)\)", page.read_text(encoding="utf-8")):
            if re.match(r"[a-z]+://", target) or target.startswith("#"):
                continue
            path = (page.parent / target.split("#")[0]).resolve()
            assert path.is_relative_to(root), f"{page.name}: {target} leaves the repository"
            assert path.exists(), f"{page.name}: {target} does not exist"
            checked += 1
    assert checked >= 8
