"""The generated docs pages are in step with the code tables."""

import pytest

from orthopost import _docs
from tests.conftest import ROOT


@pytest.mark.parametrize("name", sorted(_docs.PAGES))
def test_generated_page_is_current(name):
    on_disk = (ROOT / "docs" / name).read_text(encoding="utf-8")
    assert on_disk == _docs.PAGES[name](), f"docs/{name} is stale: run python -m orthopost._docs"
