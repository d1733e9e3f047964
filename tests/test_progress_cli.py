"""Progress bars of the long commands (``palmopt regions``, ``palmopt verify``): silent under pytest
and when piped, drawn when forced with PALMOPT_PROGRESS=1, results unchanged by them; and Ctrl-C
during ``palmopt verify`` keeps the finished trials (table, failures file, exit 130)."""

from __future__ import annotations

import importlib
import json
import os
import signal
import subprocess
import sys
import textwrap
import time
from pathlib import Path

import pytest
import shapely

from palmopt.cli import _regions_table, main
from palmopt.device import Device
from palmopt.part import Part
from palmopt.regions import regions
from palmopt.sim.verify import VerifyInterrupted, verify
from test_sim_cli import TIP_DEG, write_plan

verify_module = importlib.import_module("palmopt.sim.verify")  # palmopt.sim.verify is also a function
TRI = Part.from_vertices([[0, 0], [0.06, 0], [0.045, 0.015]], name="tri")
TRI_FILE = {"format": "palmopt-part/1", "name": "tri", "vertices": [[0, 0], [0.06, 0], [0.045, 0.015]]}

#: ``palmopt`` with Ctrl-C restored (a background job of a shell script inherits SIGINT ignored).
#: With --block-from K, trials K, K+1, ... block on the gate file named by PALMOPT_TEST_GATE (in the
#: spawned pool workers too: they import this file), and the parent writes how many trials its bar
#: has counted to the file next to the gate, so that the test interrupts at a known point.
RUNNER = textwrap.dedent('''
    import os, pathlib, signal, sys, time
    BLOCK = "--block-from" in sys.argv
    if BLOCK:
        import importlib
        verify_module = importlib.import_module("palmopt.sim.verify")  # palmopt.sim.verify is also a function

        first = int(sys.argv[sys.argv.index("--block-from") + 1])
        real = verify_module.run_trial

        def run_trial(plan, spec):
            if spec.index >= first:
                gate = pathlib.Path(os.environ["PALMOPT_TEST_GATE"])
                (gate.parent / f"started-{spec.index}").touch()
                deadline = time.monotonic() + 300
                while gate.exists() and time.monotonic() < deadline:
                    time.sleep(0.01)
            return real(plan, spec)

        verify_module.run_trial = run_trial
    if __name__ == "__main__":
        signal.signal(signal.SIGINT, signal.default_int_handler)
        argv = sys.argv[1:]
        if BLOCK:
            k = argv.index("--block-from")
            argv = argv[:k] + argv[k + 2:]
            from palmopt import progress

            update = progress.Progress.update

            def counted(self, n=1):
                update(self, n)
                gate = pathlib.Path(os.environ["PALMOPT_TEST_GATE"])
                (gate.parent / "counted").write_text(str(self.done))

            progress.Progress.update = counted
        from palmopt.cli import main
        sys.exit(main(argv))
''')


def _env(**extra: str) -> dict[str, str]:
    """The environment of a command run from a terminal-less shell: no pytest marker, no forcing."""
    env = {k: v for k, v in os.environ.items() if k not in ("PYTEST_CURRENT_TEST", "PALMOPT_PROGRESS")}
    return {**env, **extra}


def _palmopt(tmp_path: Path, *argv: str, env: dict[str, str], timeout: float = 300) -> subprocess.CompletedProcess:
    runner = tmp_path / "runner.py"
    runner.write_text(RUNNER, encoding="utf-8")
    return subprocess.run([sys.executable, str(runner), *argv], capture_output=True, text=True, env=env, timeout=timeout)


@pytest.fixture(scope="module")
def tri_map():
    return regions(TRI, Device())


def _same_regions(a: dict, b: dict) -> bool:
    if list(a) != list(b):
        return False
    for label in a:
        ra, rb = a[label], b[label]
        if shapely.to_wkb(ra.geometry) != shapely.to_wkb(rb.geometry):
            return False
        if [(p.kind, p.next_label, p.reason, shapely.to_wkb(p.line)) for p in ra.pieces] != \
           [(p.kind, p.next_label, p.reason, shapely.to_wkb(p.line)) for p in rb.pieces]:
            return False
    return True


def test_the_regions_progress_hook_sees_every_state_and_changes_nothing(tri_map):
    seen: list[str] = []
    hooked = regions(TRI, Device(), progress=lambda r: seen.append(r.label))
    assert seen == [f"{palm}:{i}-{j}" for palm in "LR" for i, j in TRI.hull_edges()]  # empty regions too
    assert _same_regions(hooked, tri_map)
    pooled: list[str] = []
    assert _same_regions(regions(TRI, Device(), workers=2, progress=lambda r: pooled.append(r.label)), tri_map)
    assert pooled == seen


def test_regions_bar_is_silent_in_tests_and_drawn_when_forced(tri_map, tmp_path, capsys):
    part = tmp_path / "tri.json"
    part.write_text(json.dumps(TRI_FILE))
    assert main(["regions", str(part)]) == 0
    out, err = capsys.readouterr()
    assert err == "" and out == _regions_table(tri_map) + "\n"
    forced = _palmopt(tmp_path, "regions", str(part), env=_env(PALMOPT_PROGRESS="1"))
    assert forced.returncode == 0, forced.stderr
    assert forced.stdout == out  # the bar goes to standard error only
    assert "regions: 100%" in forced.stderr and "6/6" in forced.stderr and "state/s" in forced.stderr


def test_show_draws_the_regions_bar_when_forced(tmp_path):
    part = tmp_path / "tri.json"
    part.write_text(json.dumps(TRI_FILE))
    out = tmp_path / "tri.png"
    quiet = _palmopt(tmp_path, "show", str(part), "--out", str(out), "--dpi", "30", env=_env())
    assert quiet.returncode == 0 and quiet.stderr == "", quiet.stderr  # piped: no bar
    assert out.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    forced = _palmopt(tmp_path, "show", str(part), "--out", str(out), "--dpi", "30", env=_env(PALMOPT_PROGRESS="1"))
    assert forced.returncode == 0, forced.stderr
    assert "regions: 100%" in forced.stderr and "6/6" in forced.stderr


def test_verify_bar_counts_pool_trials_when_forced(tmp_path, capsys):
    path = write_plan(tmp_path, TIP_DEG + 8.0)
    assert main(["verify", str(path), "--trials", "4", "--no-drops", "--seed", "3"]) == 0
    serial_out, serial_err = capsys.readouterr()
    assert serial_err == ""
    forced = _palmopt(tmp_path, "verify", str(path), "--trials", "4", "--no-drops", "--seed", "3", "--workers", "2",
                      env=_env(PALMOPT_PROGRESS="1"))
    assert forced.returncode == 0, forced.stderr
    assert forced.stdout == serial_out  # two workers, the same report
    assert "trials: 100%" in forced.stderr and "4/4" in forced.stderr


def test_ctrl_c_in_verify_keeps_the_finished_trials(tmp_path, capsys, monkeypatch):
    path = write_plan(tmp_path, TIP_DEG)  # fragile: some trials fail, so the failures file has content
    plan = json.loads(path.read_text())
    full = verify(plan, 6, 1, include_drops=False)
    real = verify_module.run_trial

    def ctrl_c_at_the_fourth(plan, spec):
        if spec.index == 3:
            raise KeyboardInterrupt
        return real(plan, spec)

    monkeypatch.setattr(verify_module, "run_trial", ctrl_c_at_the_fourth)
    with pytest.raises(VerifyInterrupted) as stop:
        verify(plan, 6, 1, include_drops=False)
    assert isinstance(stop.value, KeyboardInterrupt) and stop.value.total == 6
    assert stop.value.report.trials == full.trials[:3]
    code = main(["verify", str(path), "--trials", "6", "--seed", "1", "--no-drops"])
    out, err = capsys.readouterr()
    assert code == 130
    assert err == "palmopt verify: interrupted: 3 of 6 trials done\n"
    finished = verify_module._report(verify_module.read_plan(plan), 1, full.trials[:3], None)
    assert out.startswith(finished.table() + "\n")
    assert f"expected final state R:0-1: {finished.successes}/3 trials succeeded" in out
    saved = json.loads((tmp_path / "plan.failures.json").read_text())
    assert (saved["trials"], saved["trials_done"], saved["interrupted"]) == (6, 3, True)
    assert [f["spec"]["index"] for f in saved["failures"]] == [t.spec.index for t in full.trials[:3] if not t.success]
    assert len(saved["failures"]) == 2 and finished.successes == 1  # seed 1: trials 1 and 2 fail


def test_sigint_to_verify_on_two_workers_keeps_the_finished_trials_and_exits_130(tmp_path):
    path = write_plan(tmp_path, TIP_DEG + 8.0)
    full = verify(json.loads(path.read_text()), 6, 5, include_drops=False)
    gate = tmp_path / "gate" / "hold"
    gate.parent.mkdir()
    gate.touch()
    counted = gate.parent / "counted"
    runner = tmp_path / "runner.py"
    runner.write_text(RUNNER, encoding="utf-8")
    proc = subprocess.Popen([sys.executable, str(runner), "verify", str(path), "--trials", "6", "--seed", "5", "--no-drops",
                             "--workers", "2", "--block-from", "3"], stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                            text=True, env=_env(PALMOPT_TEST_GATE=str(gate)))
    try:
        deadline = time.monotonic() + 180
        # trials 0-2 counted by the parent's bar, and a worker blocked in trial 3 or later
        while not (counted.exists() and counted.read_text() == "3" and list(gate.parent.glob("started-*"))):
            assert proc.poll() is None, f"verify ended before the interrupt: {proc.communicate()}"
            assert time.monotonic() < deadline, "the blocking trials did not start within 180 s"
            time.sleep(0.02)
        proc.send_signal(signal.SIGINT)
        stdout, stderr = proc.communicate(timeout=120)
    finally:
        gate.unlink(missing_ok=True)
        if proc.poll() is None:
            proc.kill()
            proc.wait()
    assert proc.returncode == 130, stderr
    # no traceback, and no bar: standard error is a pipe and the pytest marker is not passed on
    assert stderr == "palmopt verify: interrupted: 3 of 6 trials done\n"
    assert "expected final state R:0-1: 3/3 trials succeeded (100.0%), seed 5" in stdout
    saved = json.loads(path.with_suffix(".failures.json").read_text())
    assert (saved["trials_done"], saved["successes"], saved["failures"]) == (3, 3, [])
    assert all(t.success for t in full.trials[:3])
