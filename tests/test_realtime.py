"""Real-time scheduling for the show's threads (robot/realtime.py): granted, refused through the user's
limits, turned off; the thread and the process are as before afterwards. Each case runs in a fresh
process: a test process may hold the memory lock for a simulator of another test."""

from __future__ import annotations

import json
import os
import subprocess
import sys
import textwrap
from pathlib import Path

import pytest
from midi_dancer.robot import realtime
from midi_dancer.robot.realtime import PRIORITY

pytestmark = pytest.mark.skipif(not hasattr(os, "sched_setscheduler"), reason="Linux scheduling")

PRELUDE = '''
import json, os, resource, threading
from midi_dancer.robot import realtime
from midi_dancer.robot.realtime import realtime_thread

def locked_kib():
    with open("/proc/self/status") as status:
        return next(int(line.split()[1]) for line in status if line.startswith("VmLck:"))

def in_a_thread(body):
    out = []
    thread = threading.Thread(target=lambda: out.append(body()))
    thread.start()
    thread.join()
    return out[0]

def policy():
    return [os.sched_getscheduler(0), os.sched_getparam(0).sched_priority]
'''


def in_fresh_process(body: str, env: dict | None = None):
    """Run `body` (after PRELUDE) in a new interpreter; what it prints as JSON on its last line."""
    run = subprocess.run([sys.executable, "-c", PRELUDE + textwrap.dedent(body)], capture_output=True, text=True,
                         timeout=60, env={**os.environ, **(env or {})}, cwd=Path(__file__).resolve().parent.parent)
    assert run.returncode == 0, run.stderr[-2000:]
    return json.loads(run.stdout.strip().splitlines()[-1])


def test_granted_the_thread_runs_fifo_with_the_memory_locked_and_is_back_after():
    if not realtime._capable(realtime._CAP_SYS_NICE) or not realtime._capable(realtime._CAP_IPC_LOCK):
        pytest.skip("this test runs where SCHED_FIFO and locking memory are allowed (root)")
    out = in_fresh_process('''
        def show():
            with realtime_thread() as got:
                during = policy() + [locked_kib()]
            return [got.priority, got.memory_locked, got.refused, got.describe()], during, policy() + [locked_kib()]
        print(json.dumps(in_a_thread(show)))
    ''')
    got, during, after = out
    assert got == [PRIORITY, True, None, f"SCHED_FIFO {PRIORITY}, memory locked"]
    assert during[:2] == [os.SCHED_FIFO, PRIORITY] and during[2] > 0
    assert after == [os.SCHED_OTHER, 0, 0]


def test_two_shows_side_by_side_keep_the_memory_locked_until_the_last_ends():
    if not realtime._capable(realtime._CAP_IPC_LOCK):
        pytest.skip("this test runs where memory may be locked")
    out = in_fresh_process('''
        first_ended, second_may_end = threading.Event(), threading.Event()
        seen = []

        def second():
            with realtime_thread():
                first_ended.wait(10)
                seen.append(locked_kib())  # the first show ended: still locked for this one
                second_may_end.set()

        thread = threading.Thread(target=second)
        with realtime_thread():
            thread.start()
        first_ended.set()
        second_may_end.wait(10)
        thread.join()
        print(json.dumps([seen[0], locked_kib()]))
    ''')
    assert out[0] > 0 and out[1] == 0


def test_refused_by_the_users_limits_it_says_which_and_changes_nothing():
    out = in_fresh_process('''
        realtime._capable = lambda bit: False  # an ordinary user: only the limits count
        limits = {resource.RLIMIT_RTPRIO: (0, 0), resource.RLIMIT_MEMLOCK: (8 << 20, 8 << 20)}
        resource.getrlimit = lambda which: limits[which]

        def show():
            with realtime_thread() as got:
                return [got.priority, got.memory_locked, got.describe()] + policy() + [locked_kib()]
        print(json.dumps(in_a_thread(show)))
    ''')
    assert out == [0, False, ("none (refused: no rtprio for this user (ulimit -r is 0); memlock limit 8192 KiB, "
                              "not unlimited)"), os.SCHED_OTHER, 0, 0]


def test_a_hard_limit_that_allows_it_raises_the_soft_one(monkeypatch):
    """The `audio` group's `rtprio 95` often comes as a hard limit with soft 0: the soft one is raised."""
    import resource

    raised = []
    monkeypatch.setattr(realtime.resource, "getrlimit", lambda which: (0, 95))
    monkeypatch.setattr(realtime.resource, "setrlimit", lambda which, limits: raised.append((which, limits)))
    assert realtime._rlimit_reaches(resource.RLIMIT_RTPRIO, PRIORITY)
    assert raised == [(resource.RLIMIT_RTPRIO, (95, 95))]
    monkeypatch.setattr(realtime.resource, "getrlimit", lambda which: (0, 3))
    assert not realtime._rlimit_reaches(resource.RLIMIT_RTPRIO, PRIORITY)
    monkeypatch.setattr(realtime.resource, "getrlimit", lambda which: (8 << 20, 8 << 20))
    assert not realtime._rlimit_reaches(resource.RLIMIT_MEMLOCK, resource.RLIM_INFINITY)  # finite is not unlimited


def test_turned_off_by_the_environment_or_not_wanted_it_is_not_asked_for():
    body = '''
        def show(wanted):
            with realtime_thread(wanted) as got:
                return [got.describe()] + policy() + [locked_kib()]
        print(json.dumps([in_a_thread(lambda: show(True)), in_a_thread(lambda: show(False))]))
    '''
    off, not_wanted = in_fresh_process(body, {"MIDI_DANCER_REALTIME": "0"})
    assert off == ["off (MIDI_DANCER_REALTIME=0)", os.SCHED_OTHER, 0, 0]
    assert not_wanted == ["none (not asked for)", os.SCHED_OTHER, 0, 0]
