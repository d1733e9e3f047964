"""palmopt.forked: results in order, bad counts refused, and Ctrl-C ends the workers at once.

Ctrl-C reaches the whole process group: before, each forked worker printed its own
KeyboardInterrupt traceback under the caller's one-line "interrupted", and the caller waited for
the batches in progress to finish.
"""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import textwrap
import time
from pathlib import Path

import pytest

from palmopt.errors import PlanningError
from palmopt.forked import forked_batches, forked_pool

ROOT = Path(__file__).resolve().parent.parent


def test_results_come_back_in_item_order_whatever_the_batches():
    items = list(range(23))
    assert forked_batches(lambda batch: [(x, os.getpid()) for x in batch], items, workers=2)[5][0] == 5
    assert [x for x, _ in forked_batches(lambda batch: [(x, 0) for x in batch], items, workers=2)] == items
    # the work really left this process
    assert os.getpid() not in {pid for _, pid in forked_batches(lambda b: [(x, os.getpid()) for x in b], items, 2)}


@pytest.mark.parametrize("bad", [0, -1, 1.5, True, "2"])
def test_a_bad_workers_count_is_one_line_naming_it(bad):
    with pytest.raises(PlanningError, match=r"workers must be a whole number >= 1, got " + repr(bad).replace(".", r"\.")):
        forked_batches(lambda b: b, [1, 2, 3], bad)
    with pytest.raises(PlanningError, match="workers must be"):
        with forked_pool(bad):
            pass


def test_an_error_in_the_caller_ends_the_workers_without_waiting():
    started = time.perf_counter()
    with pytest.raises(RuntimeError, match="caller gave up"):
        with forked_pool(2) as pool:
            pool.submit(time.sleep, 30)
            pool.submit(time.sleep, 30)
            time.sleep(0.5)
            raise RuntimeError("caller gave up")
    assert time.perf_counter() - started < 10.0  # not the 30 s the workers were sleeping


SLEEPER = textwrap.dedent("""
    import sys, time
    sys.path.insert(0, {root!r})
    from palmopt.forked import forked_batches
    print("ready", flush=True)
    try:
        forked_batches(lambda batch: [time.sleep(30) for _ in batch], [1, 2, 3, 4], workers=2)
    except KeyboardInterrupt:
        print("interrupted", file=sys.stderr)
        sys.exit(130)
""")


def test_ctrl_c_to_the_process_group_gives_one_line_and_ends_at_once(tmp_path):
    script = tmp_path / "sleeper.py"
    script.write_text(SLEEPER.format(root=str(ROOT)))
    proc = subprocess.Popen([sys.executable, str(script)], stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                            start_new_session=True, preexec_fn=lambda: signal.signal(signal.SIGINT, signal.SIG_DFL))
    try:
        assert proc.stdout.readline().strip() == b"ready"
        time.sleep(1.5)  # the workers are sleeping in their batches by now
        started = time.perf_counter()
        os.killpg(proc.pid, signal.SIGINT)  # as a terminal's Ctrl-C does
        _, err = proc.communicate(timeout=30)  # before: still waiting for the workers after 30 s
    finally:
        if proc.poll() is None:
            os.killpg(proc.pid, signal.SIGKILL)
            proc.wait()
    assert proc.returncode == 130
    assert err.decode().strip() == "interrupted"  # no worker's traceback
    assert time.perf_counter() - started < 10.0



def test_the_region_maps_pool_is_forked_pool(monkeypatch):
    # regions() streams its groups from the same pool (what Ctrl-C does there is what the tests above check)
    import importlib

    from palmopt.device import Device
    from palmopt.part_io import load_part

    regions_module = importlib.import_module("palmopt.regions")  # palmopt.regions is also the function
    opened = []

    def spy(workers):
        opened.append(workers)
        return forked_pool(workers)

    monkeypatch.setattr(regions_module, "forked_pool", spy)
    part = load_part(str(ROOT / "examples" / "parts" / "kite.json"))
    two = regions_module.regions(part, Device(), workers=2)
    assert opened == [2]
    one = regions_module.regions(part, Device(), workers=1)
    assert opened == [2]  # one process: no pool
    assert {k: r.geometry.wkb for k, r in two.items()} == {k: r.geometry.wkb for k, r in one.items()}
