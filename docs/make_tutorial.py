"""Rerun docs/tutorial.md: run every command of its ```text blocks, in order, in a clean checkout, and
check or refresh the outputs, times and header the tutorial records.

A block line ``$ COMMAND`` is a command; the lines after it, up to the next ``$`` line or the end of
the block, are its recorded output (stdout and stderr together, as a terminal shows them). A
recorded line ``...`` stands for trimmed output: any number of lines, the rest matching in order.
``palmopt`` means the repository's ``.venv/bin/palmopt``; other commands (``mkdir -p ... && cp
...``) run in bash as shown. Every command runs in one scratch directory, a ``git worktree add
--detach`` checkout of the revision asked for (default HEAD, so uncommitted changes are not in
it), with that checkout's ``palmopt`` and ``formulations`` first on ``PYTHONPATH``.

The prose holds one time per ``palmopt`` command, in the same order: parenthesised wall seconds,
``(21 s)``, or several at once, ``(10 s and 13 s)``. The header's sentence "... from a clean
checkout at commit C, on the project's machine (...)" names the revision, the machine and its load
during the run (:func:`benchmarks.pipeline.machine` / :func:`benchmarks.pipeline.revision` of the
checkout).

Run from the repository root (a few minutes on the shared 2-core machine)::

    .venv/bin/python docs/make_tutorial.py --check   # report the blocks whose output differs; exit 1 if any
    .venv/bin/python docs/make_tutorial.py --write   # rewrite outputs, times, header and images
    .venv/bin/python docs/make_tutorial.py --list    # the commands and the times recorded, nothing run

``--write`` keeps a block's ``...`` trimming where the new output still has its structure (the kept
lines found again, a trimmed group such as one region's boundary pieces taken whole) and writes the
whole output otherwise (it says which), copies the images the tutorial shows
(``images/tutorial/NAME``) from the checkout to docs/images/tutorial/, and lists the figures in the
prose around a changed block that were in its old output but are not in the new one: those are for
a human to read, as is every other figure in the prose. Both modes print a summary: per command its
exit code, wall and CPU seconds (the CPU of its processes, the machine being shared) and the time
the tutorial recorded. A command that fails is reported with its exit code and the run goes on (the
tutorial shows some on purpose: a refused start configuration exits 2).
"""

from __future__ import annotations

import argparse
import difflib
import os
import re
import resource
import shlex
import shutil
import subprocess
import sys
import tempfile
import textwrap
import time
from dataclasses import dataclass, field
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
TUTORIAL = ROOT / "docs" / "tutorial.md"
IMAGES = ROOT / "docs" / "images" / "tutorial"
ELLIPSIS = "..."
WIDTH = 100  # the tutorial's prose lines
PROMPT = "$ "
#: Output columns that hold a run's own timing, masked before comparing (``palmopt batch``'s table).
TIMED_COLUMNS: dict[str, str] = {"palmopt batch": "seconds"}
#: A time group in the prose: "(21 s)", "(10 s and 13 s)", "(0.8 s, 2.1 s and 3 s)".
TIME_GROUP = re.compile(r"\((\d+(?:\.\d+)?\s+s(?:(?:,|\s+and)\s+\d+(?:\.\d+)?\s+s)*)\)")
TIME_VALUE = re.compile(r"\d+(?:\.\d+)?(?=\s+s\b)")
HEADER = re.compile(r"at\s+commit\s+`?(?P<rev>[0-9a-f+\w-]+)`?,\s+on\s+the\s+project's\s+machine\s+\((?P<machine>[^)]*)\)")
IMAGE_LINK = re.compile(r"\]\(images/tutorial/([^)\s]+)\)")
#: Figures in prose: labels, (phi_L, phi_R) pairs, counts like 20/20, numbers.
FIGURE = re.compile(r"[LR]:\d+-\d+|\(\d+(?:\.\d+)?, \d+(?:\.\d+)?\)|\d+/\d+|(?<![\w.])\d+(?:\.\d+)?(?![\w.]*\w)")


# ------------------------------------------------------------------------------------ the document


@dataclass
class Command:
    """One ``$`` line of a block and the output the tutorial records for it."""

    text: str
    recorded: list[str]

    @property
    def is_palmopt(self) -> bool:
        return self.text.split()[0] == "palmopt"


@dataclass
class Block:
    """A ```text block: its line span in the document (fences included) and its commands."""

    first: int
    last: int
    commands: list[Command] = field(default_factory=list)


def parse_blocks(markdown: str) -> list[Block]:
    """The ```text blocks of ``markdown`` that hold at least one ``$`` command.

    Examples
    --------
    >>> doc = "Intro\\n```text\\n$ palmopt states\\nhouse: 7\\n...\\n$ ls\\n```\\n"
    >>> [(b.first, b.last, [(c.text, c.recorded) for c in b.commands]) for b in parse_blocks(doc)]
    [(1, 6, [('palmopt states', ['house: 7', '...']), ('ls', [])])]
    """
    blocks: list[Block] = []
    lines = markdown.split("\n")
    i = 0
    while i < len(lines):
        if lines[i].strip() != "```text":
            i += 1
            continue
        j = i + 1
        while j < len(lines) and lines[j].strip() != "```":
            j += 1
        if j == len(lines):
            raise ValueError(f"the ```text block opened at line {i + 1} is never closed")
        block = Block(i, j)
        for line in lines[i + 1:j]:
            if line.startswith(PROMPT):
                block.commands.append(Command(line[len(PROMPT):].strip(), []))
            elif block.commands:
                block.commands[-1].recorded.append(line.rstrip())
        if block.commands:
            blocks.append(block)
        i = j + 1
    return blocks


def commands(markdown: str) -> list[Command]:
    """Every command of the document's blocks, in order."""
    return [c for b in parse_blocks(markdown) for c in b.commands]


def prose_spans(markdown: str) -> list[tuple[int, int]]:
    """Character spans of ``markdown`` outside its fenced blocks (the prose), in order."""
    spans, start, inside, pos = [], 0, False, 0
    for line in markdown.split("\n"):
        if line.strip().startswith("```"):
            if not inside:
                spans.append((start, pos))
            else:
                start = pos + len(line) + 1
            inside = not inside
        pos += len(line) + 1
    if not inside:
        spans.append((start, len(markdown)))
    return spans


def recorded_times(markdown: str) -> list[tuple[int, int, list[str]]]:
    """The prose's time groups: (start, end, their values as written) in document order."""
    out = []
    for a, b in prose_spans(markdown):
        for m in TIME_GROUP.finditer(markdown, a, b):
            out.append((m.start(), m.end(), TIME_VALUE.findall(m.group(1))))
    return out


# ------------------------------------------------------------------------------------ matching


def _mask_timed(command: str, lines: list[str]) -> list[str]:
    """``lines`` with the values of ``command``'s timed column (``TIMED_COLUMNS``) replaced by #."""
    column = next((col for prefix, col in TIMED_COLUMNS.items() if command.startswith(prefix)), None)
    if column is None:
        return lines
    out, end = [], None
    for line in lines:
        m = re.search(rf"(?:^|  ){column}(?:  |$)", line)
        if m:
            end = line.index(column) + len(column)
        elif end is not None and re.match(r"\S", line) and len(line) >= end and line[end - 1] != " ":
            token_start = line.rfind(" ", 0, end) + 1
            if re.fullmatch(r"\d+(?:\.\d+)?", line[token_start:end]):
                line = line[:token_start].rstrip() + " #" + line[end:]  # the width goes with the value
        out.append(line)
    return out


def matches(pattern: list[str], output: list[str]) -> bool:
    """Whether ``output`` is ``pattern`` with each ``...`` line standing for any number of lines.

    Examples
    --------
    >>> matches(["a", "...", "d"], ["a", "b", "c", "d"]), matches(["a", "..."], ["b"])
    (True, False)
    """
    # reach[j]: pattern[:i] matches output[:j]
    reach = [True] + [False] * len(output)
    for p in pattern:
        if p.strip() == ELLIPSIS:
            for j in range(1, len(output) + 1):
                reach[j] = reach[j] or reach[j - 1]
        else:
            reach = [False] + [reach[j] and output[j] == p for j in range(len(output))]
    return reach[-1]


def _indent(line: str) -> int:
    return len(line) - len(line.lstrip(" "))


def _segments(pattern: list[str]) -> list[tuple[list[str], bool, bool]]:
    """The kept runs of ``pattern``: (lines, trimmed before, trimmed after)."""
    segs: list[tuple[list[str], bool, bool]] = []
    run: list[str] = []
    before = False
    for line in pattern:
        if line.strip() == ELLIPSIS:
            if run:
                segs.append((run, before, True))
                run = []
            before = True
        else:
            run.append(line)
    if run:
        segs.append((run, before, False))
    elif segs and before:
        segs[-1] = (segs[-1][0], segs[-1][1], True)
    return segs


def retrim(pattern: list[str], output: list[str]) -> list[str] | None:
    """``output`` trimmed as ``pattern`` is, or None where its structure no longer fits.

    Each kept run of the pattern is found again in ``output``: at the start (nothing trimmed
    before it) or at the output line most like its first line; it keeps its number of lines unless
    it ends inside an indented group (a header line and the lines indented under it), which is
    then taken whole, however many lines it now has (unless the pattern's next kept run resumes
    the group). Each kept line must have the indentation of
    the pattern's line it replaces.

    Examples
    --------
    >>> retrim(["R: 2 pieces", "  a 1", "  b 2", "..."], ["R: 3 pieces", "  a 1", "  b 2", "  c 3", "S: 1", "  d"])
    ['R: 3 pieces', '  a 1', '  b 2', '  c 3', '...']
    >>> retrim(["...", "total 2 held"], ["x", "total 3 held"])
    ['...', 'total 3 held']
    """
    if not any(p.strip() == ELLIPSIS for p in pattern):
        return list(output)
    out: list[str] = []
    pos = 0
    segs = _segments(pattern)
    for n, (seg, before, after) in enumerate(segs):
        if before:
            if pos >= len(output):
                return None
            score = [difflib.SequenceMatcher(None, output[i], seg[0]).ratio() for i in range(pos, len(output))]
            best = max(range(len(score)), key=lambda k: (score[k], -k))
            if score[best] < 0.5:
                return None
            start = pos + best
            out.append(ELLIPSIS)
        else:
            start = pos
        if not after:
            end = len(output)
        else:
            head = max(k for k, line in enumerate(seg) if _indent(line) <= _indent(seg[0]))
            resumes = n + 1 < len(segs) and _indent(segs[n + 1][0][0]) > _indent(seg[head])
            if head < len(seg) - 1 and not resumes:  # the run ends inside a group (not kept further on): take it whole
                g = start + head
                if g >= len(output):
                    return None
                end = g + 1
                while end < len(output) and _indent(output[end]) > _indent(output[g]):
                    end += 1
            else:
                end = start + len(seg)
            if end > len(output):
                return None
        window = output[start:end]
        if not window or any(_indent(a) != _indent(b) for a, b in zip(seg, window)):
            return None
        out.extend(window)
        pos = end
    if segs and segs[-1][2]:
        out.append(ELLIPSIS)
    return out


def seconds_text(t: float) -> str:
    """A wall time as the prose writes it: whole seconds from 10 s, one decimal below."""
    return f"{t:.0f}" if t >= 10 else f"{t:.1f}"


def _figures(text: str) -> set[str]:
    text = re.sub(r"`[^`]*`|\]\([^)]*\)|" + TIME_GROUP.pattern, " ", text)
    return set(FIGURE.findall(text))


def contradicted_figures(prose: str, old: list[str], new: list[str]) -> list[str]:
    """Figures of ``prose`` (labels, configurations, counts, numbers; not code, links or times)
    found in a command's old output ``old`` but nowhere in its new output ``new``.

    Examples
    --------
    >>> contradicted_figures("it ends in L:1-2 after 5 moves (30 s)", ["goal L:1-2, 5 moves"], ["goal L:0-1, 5 moves"])
    ['L:1-2']
    """
    old_text, new_text = "\n".join(old), "\n".join(new)

    def has(text: str, fig: str) -> bool:
        return re.search(rf"(?<![\w.]){re.escape(fig)}(?![\w]|\.\d)", text) is not None

    return sorted(f for f in _figures(prose) if has(old_text, f) and not has(new_text, f))


# ------------------------------------------------------------------------------------ running


@dataclass
class Result:
    """What one command did."""

    command: Command
    output: list[str]
    exit_code: int
    wall_s: float
    cpu_s: float
    load: float


def _checkout(rev: str, scratch: Path) -> Path:
    where = scratch / "checkout"
    subprocess.run(["git", "-C", str(ROOT), "worktree", "add", "--detach", str(where), rev], check=True,
                   capture_output=True, text=True)
    return where


def _load_pipeline(checkout: Path):
    """The checkout's benchmarks/pipeline.py, importing the checkout's palmopt (for revision())."""
    import importlib.util

    sys.path.insert(0, str(checkout))
    spec = importlib.util.spec_from_file_location("_tutorial_pipeline", checkout / "benchmarks" / "pipeline.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def _remove_checkout(where: Path) -> None:
    subprocess.run(["git", "-C", str(ROOT), "worktree", "remove", "--force", str(where)], capture_output=True, text=True)


def run_all(cmds: list[Command], checkout: Path, bin_dir: Path, timeout_s: float) -> list[Result]:
    """Run ``cmds`` in order in ``checkout`` (bash, ``palmopt`` the repository's venv command
    importing the checkout's code), printing each as it finishes."""
    bin_dir.mkdir(parents=True, exist_ok=True)
    link = bin_dir / "palmopt"
    if not link.exists():
        link.symlink_to(ROOT / ".venv" / "bin" / "palmopt")
    env = dict(os.environ, PYTHONPATH=str(checkout), PATH=f"{bin_dir}{os.pathsep}{os.environ.get('PATH', '')}",
               MPLBACKEND="Agg")
    results = []
    for n, cmd in enumerate(cmds, 1):
        cpu0 = resource.getrusage(resource.RUSAGE_CHILDREN)
        t0 = time.perf_counter()
        try:
            proc = subprocess.run(["bash", "-c", cmd.text], cwd=checkout, env=env, stdout=subprocess.PIPE,
                                  stderr=subprocess.STDOUT, text=True, timeout=timeout_s)
            text, code = proc.stdout, proc.returncode
        except subprocess.TimeoutExpired as exc:
            text = exc.stdout.decode() if isinstance(exc.stdout, bytes) else (exc.stdout or "")
            text += f"\n[make_tutorial: killed after {timeout_s:.0f} s]"
            code = -9
        wall = time.perf_counter() - t0
        cpu1 = resource.getrusage(resource.RUSAGE_CHILDREN)
        cpu = (cpu1.ru_utime - cpu0.ru_utime) + (cpu1.ru_stime - cpu0.ru_stime)
        lines = [line.rstrip() for line in text.rstrip("\n").split("\n")] if text.strip() else []
        results.append(Result(cmd, lines, code, wall, cpu, os.getloadavg()[0]))
        print(f"[{n}/{len(cmds)}] exit {code}, {wall:.1f} s wall, {cpu:.1f} s CPU: {cmd.text}", flush=True)
    return results


# ------------------------------------------------------------------------------------ rewriting


def render(result: Result) -> list[str]:
    """The output lines to record for ``result``: trimmed as before where the structure still fits."""
    trimmed = retrim(result.command.recorded, result.output)
    return trimmed if trimmed is not None else result.output


def header_text(rev: str, info: dict[str, str], loads: list[float]) -> str:
    """The header's revision-and-machine phrase for a run at ``rev`` on ``info`` (machine())."""
    return (f"at commit {rev}, on the project's machine ({info['cores']}-core {info['cpu']}, shared with other jobs: "
            f"1-minute load average {min(loads):.1f} to {max(loads):.1f} during the run, so the times are upper bounds)")


def rewrite(markdown: str, results: list[Result], header: str) -> tuple[str, list[str]]:
    """``markdown`` with the new outputs, times and header; and the notes for a human."""
    notes: list[str] = []
    lines = markdown.split("\n")
    by_text = iter(results)
    blocks = parse_blocks(markdown)
    new_blocks: list[list[str]] = []
    for block in blocks:
        body = []
        for cmd in block.commands:
            r = next(by_text)
            shown = render(r)
            if any(p.strip() == ELLIPSIS for p in cmd.recorded) and ELLIPSIS not in shown:
                notes.append(f"`{cmd.text}`: its output no longer has the structure of the trimmed one; written in full")
            body += [PROMPT + cmd.text] + shown
        new_blocks.append(body)
    for block, body in reversed(list(zip(blocks, new_blocks))):
        lines[block.first + 1:block.last] = body
    text = "\n".join(lines)
    # times: the n-th group value is the n-th palmopt command's
    walls = iter(seconds_text(r.wall_s) for r in results if r.command.is_palmopt)
    pieces, pos = [], 0
    for start, end, _ in recorded_times(text):
        group = text[start:end]
        pieces += [text[pos:start], TIME_VALUE.sub(lambda m: next(walls, m.group(0)), group)]
        pos = end
    text = "".join(pieces) + text[pos:]
    m = HEADER.search(text)
    if m is None:
        notes.append("the header's sentence 'at commit C, on the project's machine (...)' was not found; not updated")
        return text, notes
    start = text.rfind("\n\n", 0, m.start())  # the header's paragraph, wrapped again
    start = 0 if start < 0 else start + 2
    end = text.find("\n\n", m.end())
    end = len(text) if end < 0 else end
    paragraph = " ".join((text[start:m.start()] + header + text[m.end():end]).split())
    wrapped = textwrap.fill(paragraph, width=WIDTH, break_long_words=False, break_on_hyphens=False)
    return text[:start] + wrapped + text[end:], notes


def prose_notes(markdown: str, results: list[Result]) -> list[str]:
    """The figures in the prose around each changed block (up to the blocks before and after it)
    that were in its commands' old outputs and are not in the new ones."""
    notes = []
    blocks = parse_blocks(markdown)
    starts = [0] + [sum(len(x) + 1 for x in markdown.split("\n")[:b.last + 1]) for b in blocks]
    ends = [sum(len(x) + 1 for x in markdown.split("\n")[:b.first]) for b in blocks] + [len(markdown)]
    it = iter(results)
    for k, block in enumerate(blocks):
        prose = markdown[starts[k]:ends[k]] + markdown[starts[k + 1]:ends[k + 1]]
        for cmd in block.commands:
            r = next(it)
            masked = _mask_timed(cmd.text, r.output)
            if matches(_mask_timed(cmd.text, cmd.recorded), masked):
                continue
            old = [p for p in cmd.recorded if p.strip() != ELLIPSIS]
            for fig in contradicted_figures(prose, old, r.output):
                notes.append(f"`{cmd.text}`: the prose's {fig} was in its old output, not in the new one")
    return notes


def summary(results: list[Result], recorded: list[str]) -> str:
    """A table of the run: per command its exit code, wall and CPU seconds and the recorded time."""
    old = iter(recorded)
    rows = [("#", "exit", "wall s", "CPU s", "recorded s", "output", "command")]
    for n, r in enumerate(results, 1):
        same = matches(_mask_timed(r.command.text, r.command.recorded), _mask_timed(r.command.text, r.output))
        rows.append((str(n), str(r.exit_code), f"{r.wall_s:.1f}", f"{r.cpu_s:.1f}",
                     next(old, "?") if r.command.is_palmopt else "-", "same" if same else "DIFFERS", r.command.text))
    widths = [max(len(row[i]) for row in rows) for i in range(len(rows[0]) - 1)]
    out = ["  ".join(c.ljust(w) for c, w in zip(row, widths)) + "  " + row[-1] for row in rows]
    total_w, total_c = sum(r.wall_s for r in results), sum(r.cpu_s for r in results)
    out.append(f"total: {total_w:.0f} s wall, {total_c:.0f} s CPU; "
               f"{sum(r.exit_code != 0 for r in results)} command(s) exited non-zero")
    return "\n".join(out)


def _diff(cmd: Command, output: list[str]) -> str:
    return "\n".join(difflib.unified_diff(cmd.recorded, output, "recorded", "now", lineterm="", n=1))


# ------------------------------------------------------------------------------------ main


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0], formatter_class=argparse.RawDescriptionHelpFormatter)
    mode = ap.add_mutually_exclusive_group(required=True)
    mode.add_argument("--check", action="store_true", help="report the blocks whose output differs; exit 1 if any")
    mode.add_argument("--write", action="store_true", help="rewrite outputs, times, header; copy the images")
    mode.add_argument("--list", action="store_true", help="list the commands and recorded times; run nothing")
    ap.add_argument("--rev", default="HEAD", help="the revision to check out and run (default HEAD)")
    ap.add_argument("--tutorial", type=Path, default=TUTORIAL, help="the tutorial (default docs/tutorial.md)")
    ap.add_argument("--scratch", type=Path, help="the scratch directory (default a new temporary one)")
    ap.add_argument("--keep", action="store_true", help="keep the scratch checkout")
    ap.add_argument("--timeout", type=float, default=3600.0, help="seconds before a command is killed (default 3600)")
    args = ap.parse_args(argv)

    markdown = args.tutorial.read_text(encoding="utf-8")
    cmds = commands(markdown)
    times = [v for *_, values in recorded_times(markdown) for v in values]
    n_palmopt = sum(c.is_palmopt for c in cmds)
    if args.list:
        old = iter(times)
        for c in cmds:
            print(f"{next(old, '?') + ' s' if c.is_palmopt else '-':>8}  {c.text}")
    if len(times) != n_palmopt:
        print(f"make_tutorial: the prose has {len(times)} command time(s) for {n_palmopt} palmopt command(s); "
              "write one '(N s)' per palmopt command, in order", file=sys.stderr)
        return 2
    if args.list:
        return 0

    scratch = args.scratch or Path(tempfile.mkdtemp(prefix="palmopt-tutorial-"))
    checkout = _checkout(args.rev, scratch)
    try:
        pipeline = _load_pipeline(checkout)
        machine, revision = pipeline.machine, pipeline.revision
        rev = revision()
        print(f"running {len(cmds)} command(s) of {args.tutorial} at {rev} in {checkout}", flush=True)
        loads = [os.getloadavg()[0]]
        results = run_all(cmds, checkout, scratch / "bin", args.timeout)
        loads += [r.load for r in results]
        info = machine()
        print()
        print(summary(results, times))
        print(f"machine: {info['cores']}-core {info['cpu']}, load average (1, 5, 15 min) at the end "
              f"{info['load average (1, 5, 15 min) at the end']}; 1-minute load {min(loads):.1f} to {max(loads):.1f}")
        differing = [r for r in results
                     if not matches(_mask_timed(r.command.text, r.command.recorded), _mask_timed(r.command.text, r.output))]
        for r in differing:
            print(f"\n--- `{r.command.text}` (exit {r.exit_code}) differs from the tutorial:\n{_diff(r.command, r.output)}")
        notes = prose_notes(markdown, results)
        if args.write:
            text, more = rewrite(markdown, results, header_text(rev, info, loads))
            notes = more + notes
            args.tutorial.write_text(text, encoding="utf-8")
            IMAGES.mkdir(parents=True, exist_ok=True)
            for name in dict.fromkeys(IMAGE_LINK.findall(text)):
                made = checkout / name
                if made.exists():
                    shutil.copyfile(made, IMAGES / name)
                    print(f"copied {name} ({made.stat().st_size / 1000:.0f} kB) to {IMAGES.relative_to(ROOT)}/")
                else:
                    notes.append(f"the image {name} the tutorial shows was not written by any command")
            print(f"wrote {args.tutorial} ({len(differing)} command output(s) changed)")
        if notes:
            print("\nfor a human to read:")
            print("\n".join(f"- {n}" for n in notes))
        return 1 if (args.check and differing) else 0
    finally:
        if args.keep:
            print(f"kept {checkout} (remove it with git worktree remove --force {shlex.quote(str(checkout))})")
        else:
            _remove_checkout(checkout)
            if args.scratch is None:
                shutil.rmtree(scratch, ignore_errors=True)


if __name__ == "__main__":
    sys.exit(main())
