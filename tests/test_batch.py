"""palmopt batch and palmopt.progress: result lines, resume, torn lines, bad files, pool vs dask, CLI.

The real planning (one small triangle, frictionless) runs once per module, three ways at the same
time: the CLI on a spawn pool in a subprocess, a dask LocalCluster worker process, and
``palmopt.plan`` called directly in this process. The resume and atomicity mechanics use a fake
planner (monkeypatched ``palmopt.planner.plan``) so that they run in milliseconds.
"""

from __future__ import annotations

import hashlib
import io
import json
import logging
import os
import signal
import subprocess
import sys
import textwrap
import threading
import time
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path
from types import SimpleNamespace

import pytest

import palmopt
from palmopt import batch, cli, planner
from palmopt.batch import BatchError, BatchSettings, ResultsWriter, read_results, run_batch, summary_table
from palmopt.cli_batch import configure_batch_parser
from palmopt.progress import bar_wanted, progress

# an obtuse triangle: the cheapest real frictionless plan of the parts tried (2 waypoints)
TRI = {"format": "palmopt-part/1", "name": "tri", "vertices": [[0, 0], [0.06, 0], [0.045, 0.015]]}
FAST = BatchSettings(mu_max=0.0, calibration_deg=1.0)

RUNNER = textwrap.dedent('''
    import json, os, pathlib, signal, sys, time
    if "--fake-slow" in sys.argv:  # module level: spawned pool workers import this file too
        from palmopt import planner

        class FakePlan:
            def __init__(self, name):
                self.goal, self.waypoints = "L:0-1", [(10.0, 20.0)]

            def to_json(self):
                return json.dumps({"fake": True})

        def fake(part, **kw):  # instant, except for parts named "slow": they block on the test's gate
            if part.name == "slow":
                gate = pathlib.Path(os.environ["PALMOPT_TEST_GATE"])
                (gate.parent / "slow-started").touch()
                deadline = time.monotonic() + 300
                while gate.exists():
                    if time.monotonic() > deadline:
                        raise RuntimeError("the test never interrupted the slow part")
                    time.sleep(0.01)
            return FakePlan(part.name)

        planner.plan = fake
    if __name__ == "__main__":
        # Ctrl-C as on a terminal, whatever the test runner inherited: a shell script that starts a
        # job in the background (`... &`) starts it with SIGINT ignored, and Python then installs
        # no KeyboardInterrupt handler, so the SIGINT of the test would be lost
        signal.signal(signal.SIGINT, signal.default_int_handler)
        from palmopt import cli
        from palmopt.cli_batch import configure_batch_parser
        if "batch" not in [name for name, _, _ in cli._mounted_commands()]:
            mounted = cli._mounted_commands
            cli._mounted_commands = lambda: mounted() + [("batch", "plan a folder", configure_batch_parser)]
        sys.exit(cli.main([a for a in sys.argv[1:] if a != "--fake-slow"]))
''')


def _part(name: str, scale: float = 1.0) -> dict:
    return {"format": "palmopt-part/1", "name": name, "vertices": [[0, 0], [0.05 * scale, 0], [0, 0.03]]}


def _write(folder: Path, files: dict[str, object]) -> Path:
    folder.mkdir(parents=True, exist_ok=True)
    for name, content in files.items():
        (folder / name).write_text(content if isinstance(content, str) else json.dumps(content), encoding="utf-8")
    return folder


def _same_plan(plan: dict) -> dict:
    """A plan dict with each step's transitions in a fixed order: the planner lists them in an
    order that follows Python's string hashing, which differs from process to process."""
    out = json.loads(json.dumps(plan), parse_float=lambda text: round(float(text), 7))  # solver digits vary by process
    for step in out["steps"]:
        step["transitions"].sort(key=lambda t: json.dumps(t, sort_keys=True))
    return out


def _lines(path: Path) -> list[dict]:
    return [json.loads(line) for line in path.read_text(encoding="utf-8").splitlines()]


class FakePlan:
    def __init__(self, name: str) -> None:
        self.goal = f"goal-of-{name}"
        self.waypoints = [(10.0, 20.0), (60.0, 60.0)]

    def to_json(self) -> str:
        return json.dumps({"fake": self.goal})


@pytest.fixture
def fake_planner(monkeypatch):
    """palmopt.planner.plan replaced: instant, NoPlanError for parts named 'nope', records calls."""
    calls: list[str] = []
    interrupt_on: set[str] = set()

    def fake(part, mu_max=None, calibration_deg=1.0, **kw):
        calls.append(part.name)
        if part.name in interrupt_on:
            raise KeyboardInterrupt
        if part.name == "nope":
            raise palmopt.NoPlanError(f"nothing reaches one state for {part.name}")
        return FakePlan(part.name)

    monkeypatch.setattr(planner, "plan", fake)
    return SimpleNamespace(calls=calls, interrupt_on=interrupt_on)


@pytest.fixture
def cli_main(monkeypatch):
    """palmopt.cli.main with the batch subcommand mounted (as the lead's registry will)."""
    if "batch" not in [name for name, _, _ in cli._mounted_commands()]:
        mounted = cli._mounted_commands
        monkeypatch.setattr(cli, "_mounted_commands",
                            lambda: mounted() + [("batch", "plan a folder", configure_batch_parser)])
    return cli.main


# -- the real plans, once per module -------------------------------------------------------------

@pytest.fixture(scope="module")
def real(tmp_path_factory):
    from dask.distributed import LocalCluster

    root = tmp_path_factory.mktemp("batch_real")
    folder = _write(root / "catalog", {
        "tri.json": TRI,
        "broken.json": '{"format": "palmopt-part/1", "vertices": [[0, 0], [0.04',
        "flat.json": {"format": "palmopt-part/1", "name": "flat", "vertices": [[0, 0], [0.01, 0], [0.02, 0]]},
        "notes.json": {"comment": "catalog notes, not a part"},
        "old.plan.json": {"format": "palmopt-plan/1"},
    })
    runner = root / "runner.py"
    runner.write_text(RUNNER, encoding="utf-8")
    pool_out, dask_out = root / "pool.jsonl", root / "dask.jsonl"
    proc = subprocess.Popen([sys.executable, str(runner), "batch", str(folder), "--out", str(pool_out),
                             "--mu-max", "0", "--calibration-deg", "1", "--workers", "2"],
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    dask_result: dict = {}
    notes: list[str] = []
    with LocalCluster(n_workers=1, threads_per_worker=1, processes=True, dashboard_address=None,
                      silence_logs=logging.WARNING) as cluster:
        def on_cluster() -> None:
            try:
                dask_result["report"] = run_batch(folder, dask_out, FAST, scheduler=cluster.scheduler_address,
                                                  note=notes.append)
            except BaseException as exc:  # reported by the tests that use it
                dask_result["error"] = exc

        thread = threading.Thread(target=on_cluster)
        thread.start()
        direct = palmopt.plan(palmopt.load_part(folder / "tri.json"), mu_max=0.0, calibration_deg=1.0)
        thread.join(timeout=600)
    stdout, stderr = proc.communicate(timeout=600)
    return SimpleNamespace(folder=folder, pool_out=pool_out, dask_out=dask_out, rc=proc.returncode, stdout=stdout,
                           stderr=stderr, direct=direct, dask=dask_result, dask_notes=notes)


def test_real_plan_line_matches_palmopt_plan_run_directly(real):
    assert real.rc == 0, real.stderr
    lines = {r["file"]: r for r in _lines(real.pool_out)}
    assert sorted(lines) == ["broken.json", "flat.json", "tri.json"]
    tri = lines["tri.json"]
    assert tri["status"] == "plan" and tri["part"] == "tri" and tri["reason"] is None
    assert tri["sha256"] == hashlib.sha256((real.folder / "tri.json").read_bytes()).hexdigest()
    assert tri["settings"] == {"mu_max": 0.0, "calibration_deg": 1.0, "verify": False, "trials": None, "seed": None}
    assert tri["goal"] == real.direct.goal
    assert [tuple(w) for w in tri["waypoints"]] == real.direct.waypoints
    assert _same_plan(tri["plan"]) == _same_plan(json.loads(real.direct.to_json()))
    assert tri["plan"]["format"] == "palmopt-plan/1"
    assert tri["seconds"] > 0 and tri["verification"] is None


def test_dask_cluster_gives_the_local_pool_results(real):
    assert "error" not in real.dask, real.dask.get("error")
    pool = {r["file"]: r for r in _lines(real.pool_out)}
    dask = {r["file"]: r for r in _lines(real.dask_out)}
    assert sorted(dask) == sorted(pool)
    for name in pool:
        for key in ("status", "goal", "waypoints", "reason", "sha256", "settings", "part"):
            assert dask[name][key] == pool[name][key], (name, key)
    assert _same_plan(dask["tri.json"]["plan"]) == _same_plan(pool["tri.json"]["plan"])
    report = real.dask["report"]
    assert [r["file"] for r in report.records] == ["broken.json", "flat.json", "tri.json"]
    assert report.new == 3 and report.kept == 0


def test_bad_part_files_are_results_and_other_json_is_skipped_with_a_note(real):
    lines = {r["file"]: r for r in _lines(real.pool_out)}
    assert lines["broken.json"]["status"] == "error"
    assert lines["broken.json"]["reason"].startswith("part file 'broken.json' is not valid JSON (truncated?)")
    assert lines["flat.json"]["status"] == "error" and lines["flat.json"]["part"] is None
    assert "area is zero" in lines["flat.json"]["reason"]
    assert "\n" not in lines["flat.json"]["reason"]
    assert "notes.json: skipped, not a part file (no 'format' field)" in real.stderr
    assert "old.plan.json: skipped, not a part file (format 'palmopt-plan/1')" in real.stderr
    assert any("notes.json: skipped" in n for n in real.dask_notes)
    assert "Traceback" not in real.stderr


def test_cli_prints_the_summary_table_and_exits_0(real):
    assert real.rc == 0
    rows = real.stdout.splitlines()
    assert rows[0].split() == ["part", "file", "status", "goal", "waypoints", "seconds", "sim"]
    tri = next(r for r in rows if " tri.json " in r).split()
    assert tri[:5] == ["tri", "tri.json", "plan", real.direct.goal, str(len(real.direct.waypoints))]
    assert tri[-1] == "-"
    assert "3 part(s): 1 plan, 0 no plan, 2 error; 3 planned now, 0 kept from earlier runs" in real.stdout
    assert f"results: {real.pool_out}" in real.stdout


def test_rerun_of_a_finished_batch_plans_nothing(real, cli_main, capsys, fake_planner, tmp_path):
    out = tmp_path / "copy.jsonl"
    out.write_bytes(real.pool_out.read_bytes())
    assert cli_main(["batch", str(real.folder), "--out", str(out), "--mu-max", "0"]) == 0
    assert fake_planner.calls == []  # every part was found in the results
    assert out.read_bytes() == real.pool_out.read_bytes()
    assert "0 planned now, 3 kept from earlier runs" in capsys.readouterr().out


def test_verify_records_the_simulator_summary(real, fake_planner, monkeypatch, tmp_path):
    text = real.direct.to_json()
    monkeypatch.setattr(planner, "plan", lambda part, **kw: palmopt.Plan.from_json(text))
    folder = _write(tmp_path / "parts", {"tri.json": TRI})
    settings = BatchSettings(mu_max=0.0, verify=True, trials=3, seed=7)
    report = run_batch(folder, tmp_path / "r.jsonl", settings, note=lambda s: None)
    (line,) = _lines(tmp_path / "r.jsonl")
    v = line["verification"]
    from palmopt.sim.verify import verify

    direct = verify(json.loads(text), 3, 7, workers=1)
    assert line["settings"]["trials"] == 3 and line["settings"]["seed"] == 7
    assert v["trials"] == 3 and v["seed"] == 7 and v["successes"] == direct.successes
    assert v["expected_label"] == direct.expected_label == real.direct.final.label
    assert sum(t["trials"] for t in v["by_start"]) == 3
    assert len(v["failures"]) == 3 - direct.successes
    assert f"{direct.successes}/3" in summary_table(report)


# -- progress --------------------------------------------------------------------------------------

class _Terminal(io.StringIO):
    def isatty(self) -> bool:
        return True


def test_progress_bar_is_closed_by_ctrl_c_and_the_caller_keeps_what_is_done():
    screen = _Terminal()
    kept = []
    with pytest.raises(KeyboardInterrupt):
        with progress(range(10), desc="regions", enabled=True, stream=screen) as bar:
            for i in bar:
                if i == 4:
                    raise KeyboardInterrupt
                kept.append(i)
    assert kept == [0, 1, 2, 3] and bar.done == 4 and bar.closed and bar.interrupted
    drawn = screen.getvalue()
    assert "regions:" in drawn and "4/10" in drawn and drawn.endswith("\n")  # left on a fresh line
    bar.update(5)  # a late callback after close changes nothing
    assert bar.done == 4


def test_progress_plain_loop_closes_on_break_and_counts_pool_callbacks():
    screen = _Terminal()
    bar = progress(range(100), total=100, enabled=True, stream=screen)
    for i in bar:
        if i == 2:
            break
    assert bar.closed and bar.done == 2 and screen.getvalue().endswith("\n")
    with progress(total=6, desc="trials", enabled=False) as counter:
        with ThreadPoolExecutor(2) as pool:
            for f in [pool.submit(pow, 2, k) for k in range(6)]:
                f.add_done_callback(counter.callback)
    assert counter.done == 6 and counter.closed and not counter.interrupted
    with pytest.raises(TypeError, match="no iterable"):
        iter(progress(total=3, enabled=False)).__next__()


def test_progress_is_quiet_in_tests_and_pipes_and_obeys_the_environment(monkeypatch):
    assert not bar_wanted(_Terminal())  # pytest is running
    monkeypatch.delenv("PYTEST_CURRENT_TEST")
    assert bar_wanted(_Terminal()) and not bar_wanted(io.StringIO())
    monkeypatch.setenv("PALMOPT_PROGRESS", "0")
    assert not bar_wanted(_Terminal())
    monkeypatch.setenv("PALMOPT_PROGRESS", "1")
    assert bar_wanted(io.StringIO())
    silent = io.StringIO()
    for _ in progress(range(3), enabled=False, stream=silent):
        pass
    assert silent.getvalue() == ""


# -- resume and atomicity (fake planner) -----------------------------------------------------------

def _catalog(tmp_path: Path) -> Path:
    return _write(tmp_path / "parts", {"a.json": _part("a"), "b.json": _part("b", 1.2), "c.json": _part("nope", 1.4)})


def test_interrupted_batch_keeps_finished_lines_and_the_rerun_does_the_rest(tmp_path, fake_planner):
    folder, out = _catalog(tmp_path), tmp_path / "r.jsonl"
    fake_planner.interrupt_on.add("b")
    notes: list[str] = []
    with pytest.raises(KeyboardInterrupt):
        run_batch(folder, out, FAST, note=notes.append)
    assert [r["file"] for r in _lines(out)] == ["a.json"]
    assert any("interrupted: 1 new result line(s)" in n and "2 part(s) left" in n for n in notes)
    fake_planner.interrupt_on.clear()
    fake_planner.calls.clear()
    report = run_batch(folder, out, FAST, note=notes.append)
    assert fake_planner.calls == ["b", "nope"]  # a.json was not planned again
    lines = _lines(out)
    assert [r["file"] for r in lines] == ["a.json", "b.json", "c.json"]  # no duplicate
    assert [r["status"] for r in lines] == ["plan", "plan", "no plan"]
    assert lines[2]["reason"] == "nothing reaches one state for nope" and lines[2]["goal"] is None
    assert report.new == 2 and report.kept == 1 and report.counts() == {"plan": 2, "no plan": 1, "error": 0, "crash": 0}


def test_ctrl_c_between_a_line_and_its_count_still_counts_the_line(tmp_path, fake_planner, monkeypatch):
    """A SIGINT that lands while a line is being fsynced: the line is whole on disk and the
    interrupt note counts it (the note counted the writer's bookkeeping and said 0 before)."""
    folder, out = _catalog(tmp_path), tmp_path / "r.jsonl"
    fsync = os.fsync

    def fsync_then_ctrl_c(fd):
        fsync(fd)
        raise KeyboardInterrupt

    monkeypatch.setattr(batch.os, "fsync", fsync_then_ctrl_c)
    notes: list[str] = []
    with pytest.raises(KeyboardInterrupt):
        run_batch(folder, out, FAST, note=notes.append)
    monkeypatch.setattr(batch.os, "fsync", fsync)
    assert [r["file"] for r in _lines(out)] == ["a.json"]
    assert any("interrupted: 1 new result line(s)" in n and "2 part(s) left" in n for n in notes), notes


@pytest.mark.parametrize("workers", [1, 2])
def test_ctrl_c_on_the_command_line_keeps_every_finished_line(tmp_path, fake_planner, cli_main, capsys, workers):
    """SIGINT while the 'slow' part blocks on a gate file that this test holds: the interrupt
    lands at a known point (the other parts' lines on disk, the slow part started), never after the
    batch has finished, however loaded the machine is."""
    folder = _write(tmp_path / "parts", {"a.json": _part("a"), "b.json": _part("slow"), "c.json": _part("c", 1.3)})
    out = tmp_path / "r.jsonl"
    runner = tmp_path / "runner.py"
    runner.write_text(RUNNER, encoding="utf-8")
    gate = tmp_path / "gate" / "hold"
    gate.parent.mkdir()
    gate.touch()
    started = gate.parent / "slow-started"
    proc = subprocess.Popen([sys.executable, str(runner), "--fake-slow", "batch", str(folder), "--out", str(out),
                             "--workers", str(workers)], stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                            env={**os.environ, "PALMOPT_TEST_GATE": str(gate)})
    try:
        # one process: a, then the slow part blocks; two: one worker blocks on it, the other does a and c
        finished, left = (["a.json"], ["slow", "c"]) if workers == 1 else (["a.json", "c.json"], ["slow"])
        deadline = time.monotonic() + 180
        while not (started.exists() and out.exists() and out.read_bytes().count(b"\n") >= len(finished)):
            assert proc.poll() is None, f"the batch ended before the interrupt: {proc.communicate()}"
            assert time.monotonic() < deadline, "the slow part did not start within 180 s"
            time.sleep(0.02)
        proc.send_signal(signal.SIGINT)
        stdout, stderr = proc.communicate(timeout=180)  # the pool's workers are terminated, not waited for
    finally:
        gate.unlink(missing_ok=True)  # releases a blocked part if anything above failed
        if proc.poll() is None:
            proc.kill()
            proc.wait()
    assert proc.returncode == 130, stderr
    assert f"interrupted: {len(finished)} new result line(s) written" in stderr and "palmopt: interrupted" in stderr
    assert "Traceback" not in stderr
    assert sorted(r["file"] for r in _lines(out)) == finished
    assert cli_main(["batch", str(folder), "--out", str(out)]) == 0  # the rerun resumes
    assert fake_planner.calls == left
    assert sorted(r["file"] for r in _lines(out)) == ["a.json", "b.json", "c.json"]
    assert f"{3 - len(finished)} planned now, {len(finished)} kept from earlier runs" in capsys.readouterr().out


def test_a_torn_last_line_is_ignored_and_redone(tmp_path, fake_planner):
    folder, out = _catalog(tmp_path), tmp_path / "r.jsonl"
    run_batch(folder, out, FAST, note=lambda s: None)
    whole = out.read_bytes()
    last_start = whole.rstrip(b"\n").rfind(b"\n") + 1
    out.write_bytes(whole[:last_start + 40])  # killed in the middle of writing c.json's line
    seen = read_results(out)
    assert seen.torn_tail and [r["file"] for r in seen.records] == ["a.json", "b.json"]
    fake_planner.calls.clear()
    notes: list[str] = []
    run_batch(folder, out, FAST, note=notes.append)
    assert fake_planner.calls == ["nope"]
    assert any("last line was cut short" in n for n in notes)
    def undated(records: list[dict]) -> list[dict]:  # the redone line has its own times
        return [{k: v for k, v in r.items() if k not in ("finished_at", "seconds")} for r in records]

    assert out.read_bytes()[:last_start] == whole[:last_start]  # the torn fragment is gone ...
    assert undated(_lines(out)) == undated([json.loads(x) for x in whole.splitlines()])  # ... the line redone
    assert not read_results(out).torn_tail


def test_changed_content_or_settings_plan_again_and_crashes_are_retried(tmp_path, fake_planner, monkeypatch):
    folder, out = _catalog(tmp_path), tmp_path / "r.jsonl"
    run_batch(folder, out, FAST, note=lambda s: None)
    fake_planner.calls.clear()
    (folder / "a.json").write_text(json.dumps(_part("a", 0.9)), encoding="utf-8")
    run_batch(folder, out, FAST, note=lambda s: None)
    assert fake_planner.calls == ["a"]
    fake_planner.calls.clear()
    report = run_batch(folder, out, BatchSettings(mu_max=0.0, calibration_deg=2.0), note=lambda s: None)
    assert sorted(fake_planner.calls) == ["a", "b", "nope"] and report.kept == 0
    assert len(_lines(out)) == 7  # 3 + the changed a + 3 at the new calibration

    def broken(part, **kw):
        raise ZeroDivisionError("float division by zero")

    monkeypatch.setattr(planner, "plan", broken)
    (folder / "d.json").write_text(json.dumps(_part("d", 1.6)), encoding="utf-8")
    report = run_batch(folder, out, FAST, note=lambda s: None)
    crash = report.records[-1]
    assert crash["file"] == "d.json" and crash["status"] == "crash"
    assert crash["reason"] == "ZeroDivisionError: float division by zero"
    assert "1 crash (retried on rerun)" in summary_table(report)
    monkeypatch.setattr(planner, "plan", lambda part, **kw: FakePlan(part.name))
    report = run_batch(folder, out, FAST, note=lambda s: None)
    assert report.new == 1 and report.records[-1]["status"] == "plan"


def test_malformed_lines_are_ignored_and_the_file_is_locked_while_written(tmp_path, fake_planner):
    out = tmp_path / "r.jsonl"
    good = {"format": "palmopt-batch-result/1", "file": "a.json", "sha256": "0" * 64, "settings": {}, "status": "plan"}
    out.write_text(json.dumps(good) + "\nnot json\n" + json.dumps({"format": "other"}) + "\n" + json.dumps(good),
                   encoding="utf-8")
    seen = read_results(out)
    assert len(seen.records) == 2 and seen.bad_lines == [2, 3] and not seen.torn_tail
    with ResultsWriter(out) as writer:  # completes the whole last line that lacks its newline
        with pytest.raises(BatchError, match="is in use by another palmopt batch"):
            ResultsWriter(out).__enter__()
        writer.append({**good, "file": "b.json"})
    assert [r["file"] for r in read_results(out).records] == ["a.json", "a.json", "b.json"]


# -- bad requests ----------------------------------------------------------------------------------

def test_cli_errors_are_one_line_with_exit_2(tmp_path, cli_main, capsys, fake_planner):
    folder = _catalog(tmp_path)
    assert cli_main(["batch", str(tmp_path / "missing"), "--out", str(tmp_path / "r.jsonl")]) == 2
    err = capsys.readouterr().err
    assert err == f"palmopt: error: part folder '{tmp_path / 'missing'}' does not exist\n"
    cases = [(["--workers", "0"], "--workers must be a positive integer, got 0"),
             (["--mu-max", "5"], "--mu-max must be a number in [0, 2], got 5.0"),
             (["--calibration-deg", "-1"], "--calibration-deg must be in [0, 10] degrees, got -1.0"),
             (["--verify", "--trials", "0"], "--trials must be a positive integer, got 0"),
             (["--workers", "2", "--scheduler", "tcp://x:1"], "use --workers or --scheduler, not both"),
             (["--out", str(tmp_path / "nowhere" / "r.jsonl")], "the folder of --out"),
             (["--out", str(tmp_path)], "is a folder; give the results file")]
    for extra, message in cases:
        argv = ["batch", str(folder), "--out", str(tmp_path / "r.jsonl")] + extra
        assert cli_main(argv) == 2, extra
        err = capsys.readouterr().err
        assert err.startswith("palmopt: error: ") and message in err and err.count("\n") == 1, err
    with pytest.raises(SystemExit) as stop:
        cli_main(["batch", str(folder), "--out", str(tmp_path / "r.jsonl"), "--workers", "two"])
    assert stop.value.code == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "invalid int value: 'two'" in err
    assert fake_planner.calls == []
    assert not (tmp_path / "r.jsonl").exists()


def test_unreachable_scheduler_is_a_one_line_error(tmp_path, fake_planner, monkeypatch):
    monkeypatch.setattr(batch, "DASK_CONNECT_TIMEOUT_S", 0.5)
    with pytest.raises(BatchError, match=r"cannot reach the dask scheduler at 'tcp://127.0.0.1:9'"):
        run_batch(_catalog(tmp_path), tmp_path / "r.jsonl", FAST, scheduler="tcp://127.0.0.1:9", note=lambda s: None)
    assert fake_planner.calls == []


def test_empty_folder_is_an_empty_batch(tmp_path, fake_planner):
    folder = _write(tmp_path / "empty", {"settings.json": {"theme": "dark"}})
    notes: list[str] = []
    report = run_batch(folder, tmp_path / "r.jsonl", FAST, note=notes.append)
    assert report.records == [] and report.new == 0
    assert notes == ["settings.json: skipped, not a part file (no 'format' field)", f"no part files in '{folder}'"]
    assert not (tmp_path / "r.jsonl").exists()


def test_a_results_file_inside_the_folder_is_not_taken_for_a_part(tmp_path, fake_planner):
    folder = _catalog(tmp_path)
    out = folder / "results.json"  # JSON Lines under a .json name, among the parts
    notes: list[str] = []
    run_batch(folder, out, FAST, note=notes.append)
    report = run_batch(folder, out, FAST, note=notes.append)
    assert [r["file"] for r in report.records] == ["a.json", "b.json", "c.json"] and report.kept == 3
    assert len(_lines(out)) == 3 and notes == []


def test_a_malformed_scheduler_address_is_a_one_line_error(tmp_path, fake_planner):
    with pytest.raises(BatchError, match=r"cannot reach the dask scheduler at 'nonsense': missing port number"):
        run_batch(_catalog(tmp_path), tmp_path / "r.jsonl", FAST, scheduler="nonsense", note=lambda s: None)


def test_ctrl_c_during_a_cluster_run_cancels_the_rest_and_keeps_the_finished_lines(tmp_path, fake_planner,
                                                                                   monkeypatch):
    from dask.distributed import LocalCluster

    folder, out = _catalog(tmp_path), tmp_path / "r.jsonl"
    append = ResultsWriter.append

    def append_then_ctrl_c(self, record):
        append(self, record)
        raise KeyboardInterrupt  # Ctrl-C right after the first line is on disk

    monkeypatch.setattr(ResultsWriter, "append", append_then_ctrl_c)
    notes: list[str] = []
    with LocalCluster(n_workers=1, threads_per_worker=1, processes=False, dashboard_address=None,
                      silence_logs=logging.WARNING) as cluster:
        with pytest.raises(KeyboardInterrupt):
            run_batch(folder, out, FAST, scheduler=cluster.scheduler_address, note=notes.append)
        assert any("interrupted: 1 new result line(s)" in n and "2 part(s) left" in n for n in notes), notes
        (first,) = _lines(out)
        monkeypatch.setattr(ResultsWriter, "append", append)
        report = run_batch(folder, out, FAST, scheduler=cluster.scheduler_address, note=notes.append)
    assert report.kept == 1 and report.new == 2
    assert sorted(r["file"] for r in _lines(out)) == ["a.json", "b.json", "c.json"]
    assert first["file"] in {"a.json", "b.json", "c.json"}
