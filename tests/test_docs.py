"""The front door stays a front door: the README opens with the two commands a new user runs, stays
short, and every link in it and in the documents it leads to reaches a file (and a heading) of the
repository."""

import re

from conftest import ROOT

DOCUMENTS = ["README.md", "CONTRIBUTING.md", "CHANGELOG.md", "bench/README.md", *(
    str(p.relative_to(ROOT)) for p in sorted((ROOT / "docs").glob("*.md")))]


def slug(heading):
    """The anchor GitHub gives a heading: lower case, punctuation but `-` and `_` dropped, spaces as
    hyphens."""
    text = re.sub(r"[^\w\- ]", "", heading.strip().lower())
    return text.replace(" ", "-")


def anchors(path):
    return {slug(m.group(1)) for m in re.finditer(r"^#+ (.*)$", path.read_text(), re.M)}


def test_the_readme_opens_with_the_two_commands_and_stays_short():
    lines = (ROOT / "README.md").read_text().splitlines()
    assert lines[:8] == ["# pg_motion", "", "```", "bash tools/run.sh", "```", "```", "bash tools/test.sh", "```"]
    assert len(lines) <= 200, len(lines)


def test_every_link_reaches_a_file_and_a_heading():
    checked = 0
    for name in DOCUMENTS:
        path = ROOT / name
        text = path.read_text()
        # Links outside code spans and blocks.
        prose = re.sub(r"```.*?```", "", text, flags=re.S)
        prose = re.sub(r"`[^`]*`", "", prose)
        for target in re.findall(r"\]\(([^)\s]+)\)", prose):
            if re.match(r"[a-z]+://", target):
                continue
            file, _, anchor = target.partition("#")
            goal = (path.parent / file).resolve() if file else path
            assert goal.exists() and ROOT in goal.parents or goal == ROOT, f"{name}: {target}"
            if anchor:
                assert goal.is_file() and anchor in anchors(goal), f"{name}: {target}"
            checked += 1
    assert checked > 20
