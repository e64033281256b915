"""The documentation's promises, checked: README.md stays a short front page that links every
page of docs/; every relative link resolves to a file, and to a heading when it names one; every
``mavtrack ...`` line of a fenced code block parses with the real command-line parser; every
``make TARGET`` is a target of the Makefile; every repository path and ``python -m`` module named
in code exists.

Each checker returns the problems it found, so a test asserts an empty list (and prints them);
the ``test_checker_*`` tests feed each checker a bad document to show it can fail."""

from __future__ import annotations

import contextlib
import io
import re
import shlex
from dataclasses import dataclass
from pathlib import Path

import pytest

from mavtrack.cli import build_parser

ROOT = Path(__file__).resolve().parent.parent
README = ROOT / "README.md"
DOCS = ROOT / "docs"
MAKEFILE = ROOT / "Makefile"

FRONT_PAGE_MAX_BYTES = 8 * 1024  # the issue: "a front page a user reads in five minutes"

# Placeholders of the synopses that an option's type or choices would refuse, with a value the
# parser accepts. FORM (mavtrack sim --sensor-messages FORM) is checked on its own below.
PLACEHOLDERS = {
    "N": "100",
    "S": "1",
    "ID": "1",
    "FORM": "mavtrack",
    # a scenario is checked when parsed (a path, or a shipped scenario's name): a shipped one
    "F": "scenario2",
    "FILE.toml": "scenario2",
    "FILE.toml...": "scenario2",
    "NAME|FILE": "scenario2",
    "NAME|FILE.toml": "scenario2",
    "NAME|FILE.toml...": "scenario2",
}

FENCE = re.compile(r"^\s*(```|~~~)")
CODE_SPAN = re.compile(r"`([^`]+)`")  # may cross a line break, as Markdown's do
LINK = re.compile(r"(?<!!)\[[^\]]*\]\(([^)\s]+)\)")
HEADING = re.compile(r"^(#{1,6})\s+(.*?)\s*#*\s*$")
REPO_PATH = re.compile(r"(?<![\w./~-])((?:config|mavtrack|sim|tests)/[\w./*-]*)")
MAKE = re.compile(r"(?<![\w./-])make\s+([A-Za-z][\w-]*)")
PYTHON_M = re.compile(r"python3?\s+-m\s+([\w.]+)")
ALTERNATIVE = re.compile(
    r"\s\|\s+(?=mavtrack\s)"
)  # "mavtrack replay F ...  |  mavtrack replay F --to"


@dataclass(frozen=True)
class Doc:
    """A Markdown page split into its prose (fenced blocks blanked, line numbers kept) and its
    fenced blocks (each a list of (line number, line))."""

    path: Path
    prose: str
    blocks: list[list[tuple[int, str]]]

    @property
    def name(self) -> str:
        return (
            self.path.relative_to(ROOT).as_posix()
            if self.path.is_relative_to(ROOT)
            else str(self.path)
        )

    def code_text(self) -> str:
        """Everything shown as code: the inline spans and the fenced blocks."""
        spans = [m.group(1) for m in CODE_SPAN.finditer(self.prose)]
        blocks = ["\n".join(line for _, line in block) for block in self.blocks]
        return "\n".join(spans + blocks)


def parse_doc(path: Path, text: str | None = None) -> Doc:
    lines = (path.read_text(encoding="utf-8") if text is None else text).split("\n")
    prose: list[str] = []
    blocks: list[list[tuple[int, str]]] = []
    block: list[tuple[int, str]] | None = None
    for number, line in enumerate(lines, start=1):
        if FENCE.match(line):
            if block is None:
                block = []
            else:
                blocks.append(block)
                block = None
            prose.append("")
        elif block is not None:
            block.append((number, line))
            prose.append("")
        else:
            prose.append(line)
    assert block is None, f"{path}: a fenced block is not closed"
    return Doc(path, "\n".join(prose), blocks)


def doc_pages() -> list[Path]:
    return sorted(DOCS.glob("*.md"))


def all_docs() -> list[Doc]:
    return [parse_doc(path) for path in [README, *doc_pages()]]


# --- links and headings --------------------------------------------------------------------


def slug(heading: str) -> str:
    """GitHub's anchor for a heading: the text (links and code as their text), lower case,
    without punctuation other than hyphens and underscores, spaces as hyphens."""
    text = re.sub(r"\[([^\]]*)\]\([^)]*\)", r"\1", heading)
    text = re.sub(r"[^\w\- ]", "", text.replace("`", "").lower())
    return text.replace(" ", "-")


def anchors(doc: Doc) -> set[str]:
    found: set[str] = set()
    seen: dict[str, int] = {}
    for line in doc.prose.split("\n"):
        match = HEADING.match(line)
        if match is None:
            continue
        base = slug(match.group(2))
        count = seen.get(base, 0)
        seen[base] = count + 1
        found.add(base if count == 0 else f"{base}-{count}")
    return found


def link_problems(doc: Doc, resolve: dict[Path, Doc] | None = None) -> list[str]:
    """Every relative link of ``doc``'s prose (code spans left out) that names no file, or a
    heading its Markdown target does not have."""
    problems: list[str] = []
    prose = CODE_SPAN.sub("", doc.prose)
    for match in LINK.finditer(prose):
        target = match.group(1)
        if re.match(r"^[a-z][a-z0-9+.-]*:", target):  # https:, mailto:: not ours to check
            continue
        file_part, _, anchor = target.partition("#")
        path = (doc.path.parent / file_part).resolve() if file_part else doc.path
        if not path.exists():
            problems.append(f"{doc.name}: link {target!r}: no file {path}")
            continue
        if anchor and path.suffix == ".md":
            target_doc = (resolve or {}).get(path) or parse_doc(path)
            if anchor not in anchors(target_doc):
                problems.append(f"{doc.name}: link {target!r}: no heading #{anchor} in {path.name}")
    return problems


def linked_files(doc: Doc) -> set[Path]:
    prose = CODE_SPAN.sub("", doc.prose)
    return {
        (doc.path.parent / m.group(1).partition("#")[0]).resolve()
        for m in LINK.finditer(prose)
        if not re.match(r"^[a-z][a-z0-9+.-]*:", m.group(1)) and m.group(1).partition("#")[0]
    }


# --- command lines -------------------------------------------------------------------------


def command_lines(doc: Doc) -> list[tuple[int, str]]:
    """Every ``mavtrack ...`` command of the fenced blocks, with its line number: an indented line
    after one continues it (a synopsis wrapped), and ``A | B`` is two alternatives."""
    commands: list[tuple[int, str]] = []
    for block in doc.blocks:
        current: tuple[int, str] | None = None
        for number, line in block:
            stripped = line.strip().removeprefix("$ ")
            if stripped.startswith("mavtrack "):
                if current is not None:
                    commands.append(current)
                current = (number, stripped)
            elif current is not None and line[:1].isspace() and stripped:
                current = (current[0], f"{current[1]} {stripped}")
            else:
                if current is not None:
                    commands.append(current)
                current = None
        if current is not None:
            commands.append(current)
    return [(n, alt.strip()) for n, line in commands for alt in ALTERNATIVE.split(line)]


def synopsis_forms(line: str) -> tuple[str, str]:
    """The shortest and the longest command a synopsis allows: every optional ``[...]`` group
    left out, and every one put in (its brackets dropped). Brackets inside quotes are a value's,
    not a group's."""
    shortest: list[str] = []
    longest: list[str] = []
    depth = 0
    quote: str | None = None
    for ch in line:
        if quote is None and ch in "[]":
            depth += 1 if ch == "[" else -1
            if depth < 0:
                raise ValueError(f"unbalanced ']' in {line!r}")
            continue
        if quote is None and ch in "'\"":
            quote = ch
        elif ch == quote:
            quote = None
        longest.append(ch)
        if depth == 0:
            shortest.append(ch)
    if depth != 0 or quote is not None:
        raise ValueError(f"unbalanced brackets or quotes in {line!r}")
    return "".join(shortest), "".join(longest)


def argv(form: str) -> list[str]:
    """The arguments after ``mavtrack``: comments cut, placeholders given a valid value, and a
    repetition mark ``...`` dropped unless it stands for an option's value (``--set ...``)."""
    tokens = [PLACEHOLDERS.get(t, t) for t in shlex.split(form, comments=True)]
    kept = [
        t for i, t in enumerate(tokens) if t != "..." or (i > 0 and tokens[i - 1].startswith("-"))
    ]
    assert kept[0] == "mavtrack", form
    return kept[1:]


def parse_problem(args: list[str]) -> str | None:
    """What the real parser says against ``args``, or None if it takes them."""
    stderr = io.StringIO()
    try:
        with contextlib.redirect_stderr(stderr), contextlib.redirect_stdout(io.StringIO()):
            build_parser().parse_args(args)
    except SystemExit as exc:
        message = stderr.getvalue().strip().splitlines()
        return f"exit {exc.code}: {message[-1] if message else '(no message)'}"
    return None


def command_problems(doc: Doc) -> list[str]:
    problems: list[str] = []
    for number, line in command_lines(doc):
        try:
            forms = sorted(set(synopsis_forms(line)))
            for form in forms:
                problem = parse_problem(argv(form))
                if problem is not None:
                    problems.append(f"{doc.name}:{number}: {form!r}: {problem}")
        except ValueError as exc:
            problems.append(f"{doc.name}:{number}: {exc}")
    return problems


# --- make targets, paths, modules ----------------------------------------------------------


def make_targets() -> set[str]:
    targets: set[str] = set()
    for line in MAKEFILE.read_text(encoding="utf-8").splitlines():
        match = re.match(r"^([A-Za-z0-9_.$()/ -]+?)\s*:(?![=])", line)
        if match and not line.startswith("\t"):
            targets.update(match.group(1).split())
    return targets - {".PHONY"}


def make_problems(doc: Doc, targets: set[str]) -> list[str]:
    return [
        f"{doc.name}: `make {name}`: no such target in the Makefile"
        for name in MAKE.findall(doc.code_text())
        if name not in targets
    ]


def path_problems(doc: Doc, root: Path = ROOT) -> list[str]:
    problems: list[str] = []
    for raw in REPO_PATH.findall(doc.code_text()):
        path = raw.rstrip(".,")
        if not any(root.glob(path.rstrip("/"))):
            problems.append(f"{doc.name}: `{path}`: not in the repository")
    return problems


def module_problems(doc: Doc, root: Path = ROOT) -> list[str]:
    problems: list[str] = []
    for module in PYTHON_M.findall(doc.code_text()):
        if module in {"pip", "venv", "pytest", "mavtrack"}:
            if module == "mavtrack" and not (root / "mavtrack" / "__main__.py").exists():
                problems.append(f"{doc.name}: `python -m mavtrack`: no mavtrack/__main__.py")
            continue
        base = root / module.replace(".", "/")
        if not (base.with_suffix(".py").exists() or (base / "__main__.py").exists()):
            problems.append(f"{doc.name}: `python -m {module}`: no such module in the repository")
    return problems


# --- the tests -----------------------------------------------------------------------------


def report(problems: list[str]) -> str:
    return "\n" + "\n".join(problems)


def test_front_page_is_short() -> None:
    size = len(README.read_bytes())
    assert size <= FRONT_PAGE_MAX_BYTES, (
        f"README.md is {size} bytes, over {FRONT_PAGE_MAX_BYTES}: move the detail into docs/"
    )


def test_front_page_links_every_docs_page() -> None:
    pages = doc_pages()
    assert len(pages) >= 5, f"docs/ holds {len(pages)} pages"
    linked = linked_files(parse_doc(README))
    missing = [p.name for p in pages if p.resolve() not in linked]
    assert not missing, f"README.md does not link docs/{', docs/'.join(missing)}"


def test_front_page_shows_the_quick_start() -> None:
    block = [line for b in parse_doc(README).blocks for _, line in b]
    for target in ("make demo", "make test"):
        assert any(line.startswith(target) for line in block), f"README.md: no `{target}` block"


def test_every_relative_link_resolves() -> None:
    docs = all_docs()
    by_path = {d.path.resolve(): d for d in docs}
    problems = [p for d in docs for p in link_problems(d, by_path)]
    assert not problems, report(problems)
    assert sum(len(LINK.findall(d.prose)) for d in docs) >= 2 * len(docs)  # not vacuous


def test_every_command_line_parses() -> None:
    docs = all_docs()
    problems = [p for d in docs for p in command_problems(d)]
    assert not problems, report(problems)
    commands = {argv(synopsis_forms(line)[0])[0] for d in docs for _, line in command_lines(d)}
    expected = {"sim", "serve", "station", "demo", "replay", "scenario", "compare", "bench"}
    assert commands >= expected, f"no command line shown for {sorted(expected - commands)}"


def test_every_sensor_message_form_in_the_table_is_a_choice() -> None:
    """FORM of ``mavtrack sim --sensor-messages FORM`` stands for the first column of the
    inputs table: each form named there must be one the parser takes."""
    doc = parse_doc(DOCS / "inputs-and-links.md")
    rows = [line for line in doc.prose.split("\n") if line.startswith("| ") and "`" in line]
    forms = [m.group(1) for row in rows if (m := re.search(r"`([a-z_]+)`", row.split("|")[1]))]
    assert len(forms) >= 6, f"the inputs table's forms: {forms}"
    problems = [
        f"--sensor-messages {form}: {problem}"
        for form in forms
        if (problem := parse_problem(["sim", "--sensor-messages", form])) is not None
    ]
    assert not problems, report(problems)


def test_every_make_target_exists() -> None:
    targets = make_targets()
    assert {"demo", "test"} <= targets
    problems = [p for d in all_docs() for p in make_problems(d, targets)]
    assert not problems, report(problems)


def test_every_repository_path_exists() -> None:
    docs = all_docs()
    problems = [p for d in docs for p in path_problems(d)]
    assert not problems, report(problems)
    assert sum(len(REPO_PATH.findall(d.code_text())) for d in docs) >= 30  # not vacuous


def test_every_python_module_exists() -> None:
    problems = [p for d in all_docs() for p in module_problems(d)]
    assert not problems, report(problems)


# --- each checker can fail -----------------------------------------------------------------

BAD = """# Title

## A section

[ok](#a-section) [bad anchor](#no-such-heading) [bad file](no-such-file.md)
[bad anchor elsewhere](README.md#nowhere) `[not a link](nowhere.md)`
Run `make no-such-target`, read `config/no-such-file.toml`, run `python -m mavtrack.no_such`.

```
mavtrack serve --no-such-option 1
mavtrack sim [--speed fast]
mavtrack station [--tracker 1/191 ...]  |  mavtrack replay
mavtrack scenario FILE.toml [--runs N
```
"""


@pytest.fixture
def bad_doc(tmp_path: Path) -> Doc:
    (tmp_path / "README.md").write_text("# Readme\n", encoding="utf-8")
    path = tmp_path / "bad.md"
    path.write_text(BAD, encoding="utf-8")
    return parse_doc(path)


def test_checker_links(bad_doc: Doc) -> None:
    problems = link_problems(bad_doc)
    assert len(problems) == 3, report(problems)
    assert [p.split("link ")[1].split(":")[0] for p in problems] == [
        "'#no-such-heading'",
        "'no-such-file.md'",
        "'README.md#nowhere'",
    ]


def test_checker_commands(bad_doc: Doc) -> None:
    problems = command_problems(bad_doc)
    joined = "\n".join(problems)
    assert "--no-such-option" in joined
    assert "'mavtrack sim --speed fast'" in joined  # the group put in is checked too
    assert "'mavtrack replay'" in joined  # the second alternative: FILE missing
    assert "unbalanced" in joined
    assert not any("station" in p for p in problems), joined  # "1/191 ..." is a repetition
    assert len(problems) == 4, joined


def test_checker_make_paths_modules(bad_doc: Doc) -> None:
    assert make_problems(bad_doc, make_targets()) == [
        f"{bad_doc.name}: `make no-such-target`: no such target in the Makefile"
    ]
    assert path_problems(bad_doc) == [
        f"{bad_doc.name}: `config/no-such-file.toml`: not in the repository"
    ]
    assert module_problems(bad_doc) == [
        f"{bad_doc.name}: `python -m mavtrack.no_such`: no such module in the repository"
    ]


def test_slug_is_githubs() -> None:
    assert slug("The paper's method beside an IMM: `mavtrack compare`") == (
        "the-papers-method-beside-an-imm-mavtrack-compare"
    )
    assert slug("Links: every connection string a MAVLink user has") == (
        "links-every-connection-string-a-mavlink-user-has"
    )
    doc = parse_doc(Path("x.md"), "# A\n\n## A\n\n```\n# not a heading\n```\n")
    assert anchors(doc) == {"a", "a-1"}
