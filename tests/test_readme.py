"""The README's Python example runs and finds the joint; the README stays a guide and the
documentation's links resolve."""

import re
from pathlib import Path

import numpy as np

ROOT = Path(__file__).parents[1]
README = ROOT / "README.md"
MAX_LINES = 300
HEADLINE_BY = 120
LINK = re.compile(r"(?<!!)\[[^\]]*\]\(([^)\s]+)\)")


def test_readme_example_runs():
    text = README.read_text()
    code = re.search(r"```python\n(.*?)```", text, re.S).group(1)
    scope: dict = {}
    exec(compile(code, "README.md", "exec"), scope)
    est, joint = scope["est"], scope["joint"]
    assert int(est.type[0]) == int(joint.type)
    axis = est.axis[0].double().numpy()
    assert abs(float(np.dot(axis, joint.axis))) > np.cos(np.radians(2))
    assert scope["flow"].shape == (1, 300, 3)


def _prose_lines(text: str) -> list[tuple[int, str]]:
    """(1-based line number, line) outside fenced code blocks, inline code removed."""
    out, fenced = [], False
    for i, line in enumerate(text.splitlines(), 1):
        if line.lstrip().startswith("```"):
            fenced = not fenced
            continue
        if not fenced:
            out.append((i, re.sub(r"`[^`]*`", "", line)))
    return out


def _slug(heading: str) -> str:
    """GitHub's anchor for a heading: lower case, punctuation dropped, spaces to hyphens."""
    return re.sub(r"[^\w\- ]", "", heading.strip().lower()).replace(" ", "-")


def _anchors(path: Path) -> set[str]:
    text = path.read_text()
    fenced, seen, anchors = False, {}, set()
    for line in text.splitlines():
        if line.lstrip().startswith("```"):
            fenced = not fenced
        m = None if fenced else re.match(r"#{1,6}\s+(.*?)\s*#*\s*$", line)
        if m:
            base = _slug(m.group(1))
            n = seen.get(base, 0)
            seen[base] = n + 1
            anchors.add(base if n == 0 else f"{base}-{n}")
    return anchors


def test_readme_is_a_short_guide_with_contents_and_an_early_headline_table():
    text = README.read_text()
    lines = text.splitlines()
    assert len(lines) <= MAX_LINES, f"README.md has {len(lines)} lines (at most {MAX_LINES})"
    # the table of contents: a "Contents" section whose links lead to the README's headings
    start = next(i for i, line in enumerate(lines) if re.match(r"##\s+(Table of )?Contents", line))
    end = next(i for i in range(start + 1, len(lines)) if lines[i].startswith("## "))
    toc = [t for t in LINK.findall("\n".join(lines[start:end])) if t.startswith("#")]
    assert len(toc) >= 8, "the table of contents links too few sections"
    missing = [t for t in toc if t[1:] not in _anchors(README)]
    assert not missing, f"table-of-contents links without a heading: {missing}"
    # the headline table (manipulation success) ends within the first HEADLINE_BY lines
    head = next(i for i, line in enumerate(lines) if re.match(r"##\s+Headline", line))
    first = next(i for i in range(head, len(lines)) if lines[i].startswith("|"))
    last = first
    while last + 1 < len(lines) and lines[last + 1].startswith("|"):
        last += 1
    assert "ArticuRiddle" in lines[first] and last - first >= 10
    assert last + 1 <= HEADLINE_BY, f"the headline table ends at line {last + 1}"


def test_relative_links_in_readme_and_docs_resolve():
    pages = [README, *sorted((ROOT / "docs").rglob("*.md"))]
    broken = []
    for page in pages:
        for lineno, line in _prose_lines(page.read_text()):
            for target in LINK.findall(line):
                if re.match(r"[a-z][a-z0-9+.-]*:", target):  # https:, mailto:
                    continue
                path, _, anchor = target.partition("#")
                dest = (page.parent / path).resolve() if path else page
                where = f"{page.relative_to(ROOT)}:{lineno}: {target}"
                if not dest.exists():
                    broken.append(f"{where} (no such file)")
                elif anchor and dest.suffix == ".md" and anchor not in _anchors(dest):
                    broken.append(f"{where} (no such heading)")
    assert not broken, "broken links:\n" + "\n".join(broken)
