"""The generated docs pages are in step with the code tables."""

import pytest

from orthopost import _docs
from tests.conftest import ROOT


@pytest.mark.parametrize("name", sorted(_docs.PAGES))
def test_generated_page_is_current(name):
    on_disk = (ROOT / "docs" / name).read_text(encoding="utf-8")
    assert on_disk == _docs.PAGES[name](), f"docs/{name} is stale: run python -m orthopost._docs"


def _markdown_files():
    return [ROOT / "README.md", *sorted((ROOT / "docs").glob("*.md"))]


@pytest.mark.parametrize("page", _markdown_files(), ids=lambda p: p.name)
def test_relative_links_resolve(page):
    import re

    for target in re.findall(r"\]\(([^)#\s]+)(?:#[^)]*)?\)", page.read_text(encoding="utf-8")):
        if "://" in target:
            continue
        assert (page.parent / target).exists(), f"{page.name}: broken link {target}"


def test_readme_commands_exist():
    import re

    from orthopost.cli import COMMANDS, main

    text = (ROOT / "README.md").read_text(encoding="utf-8")
    code = "\n".join(re.findall(r"```sh\n(.*?)```", text, flags=re.S))
    used = set(re.findall(r"(?:^|&& )orthopost ([a-z]+)", code, flags=re.M))
    assert used and used <= set(COMMANDS)
    assert set(main.list_commands(None)) == set(COMMANDS)  # every command module loads


def test_readme_opens_with_the_two_commands():
    text = (ROOT / "README.md").read_text(encoding="utf-8")
    blocks = [b.split("\n", 1)[1] for b in text.split("```sh")[1:3]]
    assert blocks[0].startswith("pip install . && orthopost check samples/")
    assert blocks[1].startswith("pip install '.[test]' && python -m pytest")
    ci = (ROOT / ".ci" / "run").read_text()
    assert "pip install '.[test]' && python -m pytest" in ci
