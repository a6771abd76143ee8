"""The README stays a user's page: short, and every link in it leads to a file that exists."""

import re
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent


def test_the_readme_is_a_page_not_a_log():
    assert len((ROOT / "README.md").read_text(encoding="utf-8").splitlines()) <= 200


def test_every_relative_link_of_the_readme_and_the_moved_docs_resolves():
    for page in ("README.md", "docs/results.md", "docs/guide.md"):
        path = ROOT / page
        for target in re.findall(r"\]\(([^)#\s]+)(?:#[^)]*)?\)", path.read_text(encoding="utf-8")):
            if not target.startswith(("http://", "https://")):
                assert (path.parent / target).exists(), f"{page} links to {target}, which does not exist"
