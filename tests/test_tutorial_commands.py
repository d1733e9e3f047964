"""The tutorial's commands against the CLI, and docs/make_tutorial.py's block parser and matcher.

Every ``$ palmopt ...`` command of docs/tutorial.md must parse with :func:`palmopt.cli.build_parser`
(nothing is run), and every option the prose names in code (```palmopt plan --mu-max 0```,
```--start-deg PHI_L PHI_R```) must exist, so that renaming an option breaks a test, not a reader.
Running the commands is docs/make_tutorial.py's job (minutes, not a test).
"""

from __future__ import annotations

import argparse
import importlib.util
import re
import shlex
import sys
from pathlib import Path

import pytest

from palmopt.cli import build_parser

ROOT = Path(__file__).resolve().parent.parent
TUTORIAL = (ROOT / "docs" / "tutorial.md").read_text(encoding="utf-8")


def _load_make_tutorial():
    spec = importlib.util.spec_from_file_location("make_tutorial", ROOT / "docs" / "make_tutorial.py")
    module = importlib.util.module_from_spec(spec)
    sys.modules["make_tutorial"] = module  # dataclasses look their module up
    spec.loader.exec_module(module)
    return module


mt = _load_make_tutorial()
COMMANDS = [c.text for c in mt.commands(TUTORIAL) if c.is_palmopt]


def _subparsers() -> dict[str, argparse.ArgumentParser]:
    parser = build_parser()
    action = next(a for a in parser._actions if isinstance(a, argparse._SubParsersAction))
    return dict(action.choices)


def test_the_tutorial_shows_commands_of_every_kind() -> None:
    """The block parser finds the tutorial's commands (a broken fence would lose them silently)."""
    used = {shlex.split(c)[1] for c in COMMANDS}
    assert len(COMMANDS) >= 20
    assert {"states", "regions", "show", "analyze", "plan", "verify", "import", "batch"} <= used


@pytest.mark.parametrize("command", COMMANDS)
def test_tutorial_command_parses(command: str) -> None:
    argv = shlex.split(command)
    assert argv[0] == "palmopt"
    try:
        args = build_parser().parse_args(argv[1:])
    except SystemExit as exc:  # argparse's refusal: the option or argument no longer exists
        pytest.fail(f"`{command}` no longer parses (exit {exc.code})")
    assert args.command == argv[1]


def test_install_command_parses() -> None:
    """The install line of section 1 ends with a palmopt command too."""
    line = next(x for x in TUTORIAL.splitlines() if "python3 -m venv" in x)
    argv = shlex.split(line.split("&&")[-1])
    assert argv[0] == ".venv/bin/palmopt"
    assert build_parser().parse_args(argv[1:]).command == "plan"


def _inline_code() -> list[str]:
    prose = "\n".join(TUTORIAL[a:b] for a, b in mt.prose_spans(TUTORIAL))
    return re.findall(r"`([^`\n]+)`", prose)


def test_options_named_in_the_prose_exist() -> None:
    """An inline `palmopt SUB --opt ...` names a subcommand and its options; an inline `--opt ...`
    an option of some subcommand."""
    subs = _subparsers()
    every = {s for p in subs.values() for a in p._actions for s in a.option_strings}
    checked = 0
    for code in _inline_code():
        words = code.split()
        if words[0] == "palmopt" and len(words) > 1:
            assert words[1] in subs, f"`{code}`: no subcommand {words[1]!r}"
            known = {s for a in subs[words[1]]._actions for s in a.option_strings}
            for w in words[2:]:
                if w.startswith("--"):
                    assert w in known, f"`{code}`: palmopt {words[1]} has no option {w}"
                    checked += 1
        elif words[0].startswith("--"):
            assert words[0] in every, f"`{code}`: no subcommand has the option {words[0]}"
            checked += 1
    assert checked >= 5


# ------------------------------------------------------------------------------------ make_tutorial


DOC = """# T

Intro (1.5 s and 12 s); not a time: after 6 s.

```text
$ palmopt states
house: 7 states
  a  1
...
  g  7
$ mkdir -p x && cp a x/
```

Between (0.8 s):

```text
$ palmopt batch cat --mu-max 0
part   status  seconds
house  plan       12.5
...
```

    $ palmopt not a block command
"""


def test_block_parser_commands_outputs_and_times() -> None:
    blocks = mt.parse_blocks(DOC)
    assert [(b.first, b.last) for b in blocks] == [(4, 11), (15, 20)]
    cmds = mt.commands(DOC)
    assert [c.text for c in cmds] == ["palmopt states", "mkdir -p x && cp a x/", "palmopt batch cat --mu-max 0"]
    assert cmds[0].recorded == ["house: 7 states", "  a  1", "...", "  g  7"]
    assert cmds[1].recorded == [] and not cmds[1].is_palmopt
    assert [v for *_, vs in mt.recorded_times(DOC) for v in vs] == ["1.5", "12", "0.8"]


def test_ellipsis_matches_any_run_of_lines_in_order() -> None:
    pattern = ["house: 7 states", "  a  1", "...", "  g  7"]
    assert mt.matches(pattern, ["house: 7 states", "  a  1", "  g  7"])  # ... may stand for nothing
    assert mt.matches(pattern, ["house: 7 states", "  a  1", "  b", "  c", "  g  7"])
    assert not mt.matches(pattern, ["house: 7 states", "  a  1", "  b", "  g  7", "extra"])  # anchored at the end
    assert not mt.matches(pattern, ["house: 8 states", "  a  1", "  g  7"])
    assert not mt.matches(pattern, ["house: 7 states", "  g  7", "  a  1"])  # in order
    assert mt.matches(["...", "x", "...", "y", "..."], ["x", "y"])


def test_batch_seconds_are_masked_not_the_rest() -> None:
    table = ["part   status  seconds", "house  plan       12.5"]
    rerun = ["part   status  seconds", "house  plan        9.1"]
    assert mt.matches(mt._mask_timed("palmopt batch c", table), mt._mask_timed("palmopt batch c", rerun))
    assert not mt.matches(mt._mask_timed("palmopt plan", table), mt._mask_timed("palmopt plan", rerun))
    changed = ["part   status   seconds", "house  no plan     9.1"]
    assert not mt.matches(mt._mask_timed("palmopt batch c", table), mt._mask_timed("palmopt batch c", changed))


def test_retrim_keeps_the_structure_or_gives_up() -> None:
    regions = ["L:0-1: 2 pieces", "    a  1", "    b  2", "L:1-2: 1 piece", "    c  3"]
    # the first region now has three pieces: the trimmed group is taken whole
    assert mt.retrim(["L:0-1: 2 pieces", "    a  1", "    b  2", "..."],
                     ["L:0-1: 3 pieces", "    a  1", "    b  2", "    d  4"] + regions[3:]) == \
        ["L:0-1: 3 pieces", "    a  1", "    b  2", "    d  4", "..."]
    # a tail found again by its first line, whatever now precedes it
    assert mt.retrim(["...", "friction-held: 2", "  x", "  y"], ["h", "s1", "s2", "friction-held: 3", "  x", "  y", "  z"]) \
        == ["...", "friction-held: 3", "  x", "  y", "  z"]
    # an untrimmed output is recorded whole
    assert mt.retrim(["a", "b"], ["a", "c", "d"]) == ["a", "c", "d"]
    # the kept lines' indentation no longer fits: no trimming can be kept
    assert mt.retrim(["head", "one", "two", "..."], ["head", "  other", "more"]) is None
    assert mt.retrim(["a", "b", "c", "..."], ["a", "b"]) is None  # fewer lines than kept


def test_rewrite_replaces_outputs_times_and_header() -> None:
    doc = "A header at commit abc1234, on the project's machine (old\nwords) ok.\n\n" + DOC
    cmds = mt.commands(doc)
    outputs = [["house: 7 states", "  a  1", "  b  2", "  g  7"], [], ["part   status  seconds", "house  plan        3.2"]]
    results = [mt.Result(c, out, 0, w, w, 1.0) for c, out, w in zip(cmds, outputs, [2.04, 0.01, 31.6])]
    text, notes = mt.rewrite(doc, results, "at commit def5678, on the project's machine (new words)")
    assert text.startswith("A header at commit def5678, on the project's machine (new words) ok.\n\n# T\n")
    assert "Intro (2.0 s and 32 s); not a time: after 6 s." in text  # the 1st and 3rd commands are palmopt's
    assert "Between (0.8 s)" in text  # a third time group with no palmopt command left is not touched
    new_blocks = mt.parse_blocks(text)
    assert new_blocks[0].commands[0].recorded == ["house: 7 states", "  a  1", "...", "  g  7"]  # trimmed as before
    assert new_blocks[1].commands[0].recorded == ["part   status  seconds", "house  plan        3.2", "..."]
    assert notes == []
    # an output that lost the trimmed structure is written whole, and said so
    results[0].output = ["house: no states"]
    text, notes = mt.rewrite(doc, results, "at commit def5678, on the project's machine (new words)")
    assert mt.rewrite(text, results, "at commit def5678, on the project's machine (new words)")[0] == text  # stable
    assert mt.parse_blocks(text)[0].commands[0].recorded == ["house: no states"]
    assert notes == ["`palmopt states`: its output no longer has the structure of the trimmed one; written in full"]


def test_contradicted_figures_names_what_the_new_output_lost() -> None:
    prose = "The plan starts at (30, 50) and takes 5 moves to L:1-2 (373 s); see `palmopt plan --mu-max 0`."
    old = ["house: plan to L:1-2 from an unknown start at (30, 50) deg", "5 moves"]
    new = ["house: plan to L:0-1 from an unknown start at (40, 60) deg", "5 moves"]
    assert mt.contradicted_figures(prose, old, new) == ["(30, 50)", "L:1-2"]
    assert mt.contradicted_figures(prose, old, old) == []
