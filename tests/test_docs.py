"""The documentation and project files stay true to the tree.

- every ``docs/<file>.md`` cited in the sources, tests, notebooks, benchmarks and the docs
  themselves exists, and so does the section when a citation names one (``#anchor``, the
  anchor GitHub makes of a heading);
- nothing cites the team's old sheet, which is not in the repository (its content is in
  ``docs/`` now), except the files of `TODO_OLD_SHEET`;
- ``CITATION.cff`` parses, cites the paper, and carries the package's version; the version
  is set once, in ``pyproject.toml``; ``LICENSE`` matches pyproject's licence.
"""

import importlib.metadata
import re
from pathlib import Path

import yaml

import ddp_pin

ROOT = Path(__file__).resolve().parent.parent
DOCS = ROOT / "docs"
#: the files of docs/ other modules cite by name (issue 12).
DOC_FILES = (
    "problem.md",
    "algorithm.md",
    "closed_forms.md",
    "regulator.md",
    "benchmarks.md",
    "findings.md",
)
#: where citations are looked for.
CITING = ("ddp_pin", "tests", "benchmarks", "notebooks", "docs", "robots", ".ci")
TEXT = {".py", ".md", ".ipynb", ".toml", ".cff", ".urdf", ".txt", ".cfg", ".yml", ".yaml", ""}
SKIP_DIRS = {
    ".git",
    "build",
    "dist",
    "__pycache__",
    ".pytest_cache",
    ".ruff_cache",
    ".hypothesis",
    ".ipynb_checkpoints",
    "reproduction",
}

OLD_SHEET = "REFERENCE" + ".md"  # spelt in two parts so that this file does not cite it
#: TODO(lead, issue 12): files that still cite the old sheet; remove each entry once its
#: file cites the matching docs/<file>.md#section instead. ``"*"``: the whole file;
#: otherwise the one line snippet allowed. A stale entry fails `test_todo_is_current`.
TODO_OLD_SHEET = {
    # a URDF comment: editing it is a change of the bundled robot's file
    "robots/cartesian.urdf": "*",
    # an error message (code, not a docstring); docs/findings.md#crocoddyl-and-pinocchio
    "benchmarks/compare_crocoddyl.py": "dynamics as Pinocchio (" + OLD_SHEET + " 2)",
}

CITATION = re.compile(r"(?<![\w/.-])docs/([\w./-]+?\.md)(?:#([\w-]+))?")


def _files(roots=CITING):
    for top in roots:
        base = ROOT / top
        if not base.exists():
            continue
        for path in sorted(base.rglob("*")):
            rel = path.relative_to(ROOT)
            if any(
                part in SKIP_DIRS or part.startswith(".venv") or part.endswith(".egg-info")
                for part in rel.parts[:-1]
            ):
                continue
            if path.is_file() and path.suffix in TEXT:
                yield path
    for name in ("README.md", "CHANGELOG.md", "pyproject.toml", "CITATION.cff"):
        if (ROOT / name).exists():
            yield ROOT / name


def _read(path: Path) -> str:
    return path.read_text(encoding="utf-8", errors="replace")


def slug(heading: str) -> str:
    """The anchor GitHub gives a markdown heading: lower case, punctuation dropped,
    spaces to hyphens (``## The paper's method`` -> ``the-papers-method``)."""
    text = re.sub(r"[^\w\- ]", "", heading.strip().lower())
    return text.replace(" ", "-")


def anchors(path: Path) -> set[str]:
    out, fenced = set(), False
    for line in _read(path).splitlines():
        if line.startswith("```"):
            fenced = not fenced
        elif not fenced and (m := re.match(r"#{1,6}\s+(.*?)\s*#*\s*$", line)):
            out.add(slug(m.group(1)))
    return out


def citations():
    for path in _files():
        for n, line in enumerate(_read(path).splitlines(), 1):
            for m in CITATION.finditer(line):
                yield path.relative_to(ROOT).as_posix(), n, m.group(1), m.group(2)


def test_the_docs_are_there():
    missing = [name for name in DOC_FILES if not (DOCS / name).is_file()]
    assert not missing, f"docs/ lacks {missing}"


def test_slug_follows_github():
    assert slug("The paper's method") == "the-papers-method"
    assert slug("Both Euler schemes, rest to rest") == "both-euler-schemes-rest-to-rest"
    assert slug("compare_crocoddyl.py") == "compare_crocoddylpy"


def test_every_cited_doc_and_section_exists():
    found, broken = 0, []
    for where, line, name, anchor in citations():
        found += 1
        target = DOCS / name
        if not target.is_file():
            broken.append(f"{where}:{line}: docs/{name} does not exist")
        elif anchor and anchor not in anchors(target):
            broken.append(
                f"{where}:{line}: docs/{name} has no section #{anchor} (sections: "
                f"{', '.join(sorted(anchors(target)))})"
            )
    assert found >= 20  # the scan sees the citations (a broken regex finds none)
    assert not broken, "\n".join(broken)


def _cites_old_sheet():
    for path in _files():
        if path == Path(__file__).resolve():
            continue
        rel = path.relative_to(ROOT).as_posix()
        for n, line in enumerate(_read(path).splitlines(), 1):
            if OLD_SHEET in line:
                yield rel, n, line


def test_nothing_cites_the_old_sheet():
    bad = []
    for rel, n, line in _cites_old_sheet():
        allowed = TODO_OLD_SHEET.get(rel)
        if allowed == "*" or (allowed and allowed in line):
            continue
        bad.append(f"{rel}:{n}: {line.strip()}")
    assert not bad, (
        "cite docs/<file>.md#section instead of the old sheet, which is not in "
        "the repository:\n" + "\n".join(bad)
    )


def test_todo_is_current():
    """Each TODO entry still names a citation; one that does not must be removed."""
    citing = {rel: [] for rel in TODO_OLD_SHEET}
    for rel, _, line in _cites_old_sheet():
        if rel in citing:
            citing[rel].append(line)
    stale = [
        rel
        for rel, allowed in TODO_OLD_SHEET.items()
        if not any(allowed == "*" or allowed in line for line in citing[rel])
    ]
    assert not stale, f"remove {stale} from TODO_OLD_SHEET: they no longer cite the old sheet"


# --------------------------------------------------------------------------- project files
def _pyproject() -> dict:
    """The version and licence of pyproject's [project] table (tomllib is Python 3.11+)."""
    text = _read(ROOT / "pyproject.toml")
    project = text.split("[project]", 1)[1].split("\n[", 1)[0]
    version = re.search(r'^version\s*=\s*"([^"]+)"', project, re.M).group(1)
    licence = re.search(r'^license\s*=\s*\{\s*text\s*=\s*"([^"]+)"', project, re.M).group(1)
    return {"project": {"version": version, "license": {"text": licence}}}


def test_version_is_set_once():
    version = _pyproject()["project"]["version"]
    assert ddp_pin.__version__ == version
    assert importlib.metadata.version("ddp-pin") == version  # reinstall after a bump


def test_version_of_a_source_tree_never_installed(monkeypatch):
    def not_installed(name):
        raise importlib.metadata.PackageNotFoundError(name)

    monkeypatch.setattr(importlib.metadata, "version", not_installed)
    assert ddp_pin._version() == _pyproject()["project"]["version"]


def test_citation_file():
    cff = yaml.safe_load(_read(ROOT / "CITATION.cff"))
    assert cff["cff-version"] == "1.2.0"
    for key in ("message", "title", "authors"):
        assert cff[key], key
    assert cff["type"] == "software"
    assert str(cff["version"]) == ddp_pin.__version__
    assert cff["license"] == _pyproject()["project"]["license"]["text"]
    papers = [
        r
        for r in cff.get("references", []) + [cff.get("preferred-citation") or {}]
        if r.get("title") == "Design of robotic discrete minimum energy regulator"
    ]
    assert len(papers) == 1
    paper = papers[0]
    assert paper["type"] == "article" and paper["year"] == 1991
    assert paper["authors"][0]["family-names"] == "Bestaoui"


def test_license_matches_pyproject():
    assert _pyproject()["project"]["license"]["text"] == "BSD-3-Clause"
    text = _read(ROOT / "LICENSE")
    assert text.startswith("BSD 3-Clause License")
    assert "the ddp-pin developers" in text.splitlines()[2]
    assert "Neither the name of the copyright holder" in text


def test_changelog_has_unreleased_and_the_current_version():
    """Keep a Changelog: an Unreleased section, and one per release with its date."""
    text = _read(ROOT / "CHANGELOG.md")
    assert "keepachangelog.com" in text
    assert re.search(r"^## Unreleased$", text, re.M)
    version = re.escape(ddp_pin.__version__)
    assert re.search(rf"^## {version} - \d{{4}}-\d{{2}}-\d{{2}}$", text, re.M), version
