"""Every command the README (and docs/) shows works as written.

Each `markerflow ...` line of a shell block, and each inline `markerflow ...` span, is parsed
against the real command tree: the subcommands must exist, every option it names must exist,
options get their values, required ones are there, no argument is left over. Placeholders
follow the README's usage notation: ``[optional]`` groups (tried without and with), ``a | b``
alternatives (each tried), ``...`` repeats, ``auto|none`` value lists. Each form is then run
with ``--help`` appended (the real parser rejects unknown options first), and the cheap ones
(`models list`, `synth list`) run for real. Each `make TARGET [VAR=value]` must be a target of
the Makefile, with variables it reads, and dry-run (`make -n`), and the `markerflow` lines of
its recipe are checked the same way.
"""

from __future__ import annotations

import re
import shlex
import subprocess
from collections.abc import Iterator
from dataclasses import dataclass
from functools import cache
from pathlib import Path
from typing import Any

import pytest
import typer
import typer.main
from typer.testing import CliRunner

from services.cli.main import app

ROOT = Path(__file__).resolve().parents[1]
DOCS = [ROOT / "README.md", *sorted((ROOT / "docs").rglob("*.md"))]
SHELL = {"sh", "bash", "shell", "console"}
#: Commands cheap and safe enough to run for real (no data, no writes).
RUN_FOR_REAL = {("models", "list"), ("synth", "list")}


@dataclass(frozen=True)
class Snippet:
    doc: str
    line: int
    text: str  # one command, continuation lines joined
    inline: bool = False  # a `markerflow ...` span of prose: it may leave out what is required

    def __str__(self) -> str:
        return f"{self.doc}:{self.line}: {self.text}"


def shell_lines(text: str, doc: str = "README.md") -> Iterator[Snippet]:
    """Each line of the shell blocks, continuations joined; then inline `markerflow ...`."""
    lines = text.splitlines()
    inside = False
    lang = ""
    pending: tuple[int, str] | None = None
    for n, line in enumerate(lines, 1):
        if line.lstrip().startswith("```"):
            inside, lang = not inside, line.strip()[3:].strip().lower()
            continue
        if not inside or lang not in SHELL:
            continue
        start, joined = pending or (n, "")
        joined += " " + line.strip().removeprefix("$ ")
        if joined.endswith("\\"):
            pending = (start, joined[:-1])
            continue
        pending = None
        yield Snippet(doc, start, joined.strip())
    prose = strip_blocks(text)
    for m in re.finditer(r"(?<!`)`((?:markerflow|make) [^`]+)`", prose):
        line = prose[: m.start()].count("\n") + 1
        yield Snippet(doc, line, " ".join(m.group(1).split()), inline=True)


def strip_blocks(text: str) -> str:
    """``text`` with fenced blocks blanked (line numbers kept)."""
    return re.sub(r"```.*?```", lambda m: "\n" * m.group(0).count("\n"), text, flags=re.DOTALL)


def tokens(snippet: str) -> list[str]:
    """The words of one command, its ``# comment`` dropped."""
    try:
        return shlex.split(snippet, comments=True)
    except ValueError:  # an apostrophe in a comment or in prose
        return snippet.split("#")[0].split()


# --- the usage notation -------------------------------------------------------------------


def _is_option(tok: str) -> bool:
    return tok.startswith("-") and tok != "-" and not re.fullmatch(r"-\d+(\.\d+)?", tok)


def _groups(words: list[str]) -> list[list[str]]:
    """Words split into option groups: an option and the values after it."""
    out: list[list[str]] = []
    for w in words:
        if _is_option(w) or not out:
            out.append([w])
        else:
            out[-1].append(w)
    return out


def _alternatives(words: list[str]) -> list[list[str]]:
    """``... --a X | --b Y | --c Z --d W`` -> each of --a/--b/--c with the rest."""
    if "|" not in words:
        return [words]
    segments: list[list[str]] = [[]]
    for w in words:
        if w == "|":
            segments.append([])
        else:
            segments[-1].append(w)
    first, last = _groups(segments[0]), _groups(segments[-1])
    head = [w for g in first[:-1] for w in g]
    tail = [w for g in last[1:] for w in g]
    choices = [first[-1], *segments[1:-1], last[0]]
    return [head + choice + tail for choice in choices]


def _optional(words: list[str], keep: bool) -> list[str]:
    """Bracketed groups dropped (``keep`` False) or kept without their brackets."""
    out, depth = [], 0
    # `[--c3d ...]`: "more of the option before", shown already
    pairs = {i for i, w in enumerate(words[:-1]) if w.startswith("[") and words[i + 1] == "...]"}
    words = [w for i, w in enumerate(words) if i not in pairs and i - 1 not in pairs]
    for w in words:
        opens, closes = w.count("["), w.count("]")
        bare = w.replace("[", "").replace("]", "")
        if (depth == 0 and opens == 0) or keep:
            if bare:
                out.append(bare)
        depth += opens - closes
    return out


def forms(snippet: str) -> list[list[str]]:
    """The concrete argument lists a usage line stands for (without the program name)."""
    words = tokens(snippet)[1:]
    seen: list[list[str]] = []
    for keep in (False, True):
        for alt in _alternatives(_optional(words, keep)):
            concrete = [w.split("|")[0] if "|" in w else w for w in alt if w != "..."]
            if concrete not in seen:
                seen.append(concrete)
    return seen


# --- checking a form against the command tree ---------------------------------------------


@cache
def _cli() -> Any:
    return typer.main.get_command(app)


def resolve(args: list[str]) -> tuple[list[str], Any, list[str]]:
    """(command path, click command, remaining args) for ``args``; raises LookupError."""
    cmd, path = _cli(), []
    ctx = typer.Context(cmd, info_name="markerflow")
    while hasattr(cmd, "get_command") and args and not _is_option(args[0]):
        sub = cmd.get_command(ctx, args[0])
        if sub is None:
            where = " ".join(["markerflow", *path])
            raise LookupError(f"{where!r} has no command {args[0]!r}")
        path.append(args[0])
        cmd, args = sub, args[1:]
        ctx = typer.Context(cmd, info_name=path[-1], parent=ctx)
    if hasattr(cmd, "get_command"):
        raise LookupError(f"{' '.join(['markerflow', *path])!r} needs a subcommand")
    return path, cmd, args


def problems(args: list[str]) -> list[str]:
    """What is wrong with ``markerflow ARGS`` (empty: nothing): unknown commands or options,
    options without their value, missing required parameters, arguments left over."""
    try:
        path, cmd, rest = resolve(args)
    except LookupError as exc:
        return [str(exc)]
    options = {o: p for p in cmd.params if p.param_type_name == "option" for o in p.opts}
    options |= {o: p for p in cmd.params if p.param_type_name == "option" for o in p.secondary_opts}
    found: list[str] = []
    given: set[str] = set()
    positional: list[str] = []
    i = 0
    while i < len(rest):
        word = rest[i]
        i += 1
        if not _is_option(word):
            positional.append(word)
            continue
        name, eq, value = word.partition("=")
        param = options.get(name)
        if param is None:
            found.append(f"no such option: {name} (`markerflow {' '.join(path)} --help`)")
            i += 0 if i >= len(rest) or _is_option(rest[i]) else 1  # its value, if any
            continue
        given.add(param.name)
        if param.is_flag or param.count or eq:
            continue
        wanted = max(param.nargs, 1)
        values = rest[i : i + wanted]
        if len(values) < wanted or any(_is_option(v) for v in values):
            found.append(f"option {name} needs {wanted} value(s)")
        i += wanted
    arguments = [p for p in cmd.params if p.param_type_name == "argument"]
    room = None if any(p.nargs == -1 for p in arguments) else sum(p.nargs for p in arguments)
    if room is not None and len(positional) > room:
        found.append(f"unexpected extra argument(s): {' '.join(positional[room:])}")
    taken = len(positional)
    for p in arguments:
        if p.required and p.nargs > 0 and taken < p.nargs:
            found.append(f"missing argument {p.name.upper()}")
        taken -= max(p.nargs, 0)
    for p in cmd.params:
        if p.param_type_name == "option" and p.required and p.name not in given:
            found.append(f"missing option {p.opts[-1]}")
    return found


#: What prose may leave out when it names a command or an option in passing.
_INCOMPLETE = ("missing ", "needs a subcommand", " needs ")


def check(snippet: str, inline: bool = False) -> list[str]:
    """Every problem of every form of ``snippet`` (a `markerflow ...` line); ``inline``: only
    commands and options that do not exist."""
    found = []
    for args in forms(snippet):
        for p in problems(args):
            if not (inline and any(part in p for part in _INCOMPLETE)):
                found.append(f"{' '.join(args)}: {p}")
    return found


# --- make -----------------------------------------------------------------------------------


def make_targets(makefile: str) -> set[str]:
    return set(re.findall(r"^([A-Za-z0-9_.-]+)\s*:(?!=)", makefile, flags=re.MULTILINE))


def check_make(snippet: str, makefile: str) -> list[str]:
    words = tokens(snippet)[1:]
    found = []
    targets = make_targets(makefile)
    for w in words:
        var, eq, _ = w.partition("=")
        if eq and not re.search(rf"\$\({var}\)|^{var}\s*[?:]?=", makefile, flags=re.MULTILINE):
            found.append(f"the Makefile reads no variable {var}")
        elif not eq and w not in targets:
            found.append(f"no make target {w!r} (targets: {', '.join(sorted(targets))})")
    return found


# --- the tests ----------------------------------------------------------------------------


def _snippets() -> list[Snippet]:
    return [s for doc in DOCS for s in shell_lines(doc.read_text(), doc.name)]


def _ids(snippets: list[Snippet]) -> list[str]:
    return [f"{s.doc}:{s.line}:{s.text[:60]}" for s in snippets]


MARKERFLOW = [s for s in _snippets() if s.text.startswith("markerflow ")]
MAKE = [s for s in _snippets() if s.text.startswith("make ")]


def test_the_docs_show_commands() -> None:
    assert len(MARKERFLOW) >= 20 and len(MAKE) >= 2, [str(s) for s in MARKERFLOW + MAKE]


@pytest.mark.parametrize("snippet", MARKERFLOW, ids=_ids(MARKERFLOW))
def test_markerflow_command_parses(snippet: Snippet) -> None:
    assert check(snippet.text, snippet.inline) == [], str(snippet)


@pytest.mark.parametrize("snippet", MARKERFLOW, ids=_ids(MARKERFLOW))
def test_markerflow_command_runs(snippet: Snippet) -> None:
    """Each form with --help appended through the real parser, or run for real."""
    for args in forms(snippet.text):
        if check(" ".join(["markerflow", *map(shlex.quote, args)])):
            continue  # reported by test_markerflow_command_parses
        path, _, _ = resolve(args)
        run = tuple(path) in RUN_FOR_REAL
        result = CliRunner().invoke(app, args if run else [*args, "--help"])
        assert result.exit_code == 0, f"{snippet}\n{' '.join(args)}:\n{result.output}"
        assert result.output.strip(), str(snippet)


@pytest.mark.parametrize("snippet", MAKE, ids=_ids(MAKE))
def test_make_target_exists_and_dry_runs(snippet: Snippet) -> None:
    makefile = (ROOT / "Makefile").read_text()
    assert check_make(snippet.text, makefile) == [], str(snippet)
    dry = subprocess.run(
        ["make", "-n", *tokens(snippet.text)[1:]],
        cwd=ROOT,
        capture_output=True,
        text=True,
        timeout=60,
    )
    assert dry.returncode == 0, f"{snippet}\n{dry.stderr}"
    for line in dry.stdout.splitlines():  # the recipe's own markerflow commands
        m = re.search(r"(?:^|/)(markerflow \S.*)$", line.strip())
        if m:
            assert check(m.group(1)) == [], f"{snippet}: its recipe runs {m.group(1)}"


# --- the checker itself, on made-up snippets -------------------------------------------------

WRONG = [
    ("markerflow kinematics --statc s.trc --trial t.trc --height 1.7 --mass 70 -o out/", "--statc"),
    ("markerflow process SESSION_DIR --no-such-flag", "no such option: --no-such-flag"),
    ("markerflow process SESSION_DIR [--pose stub] [--nope N]", "no such option: --nope"),
    ("markerflow bench pose --model X | --tinyy", "no such option: --tinyy"),
    ("markerflow bench nosuch --quick", "has no command 'nosuch'"),
    ("markerflow enhance a.trc b.trc --height 1.7 --mass 70 -o m.trc", "extra argument(s): b.trc"),
    ("markerflow enhance a.trc --mass 70 -o m.trc", "missing option --height"),
    ("markerflow enhance a.trc --height --mass 70 -o m.trc", "option --height needs 1 value"),
    ("markerflow sample OUT_DIR", "missing argument"),
]


@pytest.mark.parametrize(("snippet", "problem"), WRONG, ids=[w[1] for w in WRONG])
def test_a_wrong_command_fails(snippet: str, problem: str) -> None:
    found = check(snippet)
    assert any(problem in p for p in found), found


def test_a_wrong_readme_fails(tmp_path: Path) -> None:
    text = "# x\n\n```sh\nmarkerflow process SESSION_DIR \\\n    --cutoff-hz 6 --bogus 1\n```\n"
    (snippet,) = list(shell_lines(text))
    assert snippet.line == 4 and snippet.text.endswith("--bogus 1")
    assert check(snippet.text) == [
        "process SESSION_DIR --cutoff-hz 6 --bogus 1: no such option: --bogus "
        "(`markerflow process --help`)"
    ]


def test_the_notation_expands() -> None:
    assert forms("markerflow bench pose --model blazepose-full | --model NAME | --tiny") == [
        ["bench", "pose", "--model", "blazepose-full"],
        ["bench", "pose", "--model", "NAME"],
        ["bench", "pose", "--tiny"],
    ]
    assert forms("markerflow process S [-o OUT] [--sync auto|none]  # note") == [
        ["process", "S"],
        ["process", "S", "-o", "OUT", "--sync", "auto"],
    ]
    assert forms("markerflow calibrate import --toml A | --opencap C=P ... -o c.json")[1] == [
        "calibrate",
        "import",
        "--opencap",
        "C=P",
        "-o",
        "c.json",
    ]


@pytest.mark.parametrize(
    ("snippet", "problem"),
    [("make no-such-target", "no make target 'no-such-target'"), ("make demo NOPE=1", "NOPE")],
)
def test_a_wrong_make_target_fails(snippet: str, problem: str) -> None:
    found = check_make(snippet, (ROOT / "Makefile").read_text())
    assert any(problem in p for p in found), found
