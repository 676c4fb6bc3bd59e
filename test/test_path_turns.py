"""Whose turn a path is (nodes/path_turns.py): started where it is received when idle, else queued, one at a time."""

from __future__ import annotations

import threading
import time
from dataclasses import dataclass

import pytest

from prrr_planner.nodes.path_turns import PathTurns, Steps


@dataclass(frozen=True)
class Started:
    job: object
    thread: str


class Node:
    """The steps of a planner, recorded: which thread ran each, and that no two overlap."""

    def __init__(self, idle_period=10.0, refuse=(), crash=()):
        self.log, self.refuse, self.crash = [], set(refuse), set(crash)
        self.ready = True                         # a path could start without waiting
        self.failing_report = False               # reporting an error fails too
        self.start_gate = threading.Event()       # a start waits for it
        self.start_gate.set()
        self.in_hand = 0                          # steps running now (must never exceed 1)
        self.overlap = False
        self.hold = threading.Event()
        self.hold.set()
        self.finished = threading.Event()
        self._idle_period = idle_period
        self.turns = PathTurns(Steps(ready=lambda: self.ready, snapshot=lambda: "context", start=self.start,
                                     finish=self.finish,
                                     supersede=self.supersede, idle=self.idle, failed=self.failed,
                                     idle_period=lambda: self._idle_period))

    def _enter(self):
        self.in_hand += 1
        self.overlap |= self.in_hand > 1

    def start(self, job, context):
        self._enter()
        try:
            assert context == "context"
            self.log.append(("start", job.seq, threading.current_thread().name))
            self.start_gate.wait(5.0)
            if job.seq in self.crash:
                raise RuntimeError("boom")
            if job.seq in self.refuse:
                self.log.append(("refused", job.seq))
                return None
            return Started(job, threading.current_thread().name)
        finally:
            self.in_hand -= 1

    def finish(self, started):
        self._enter()
        try:
            self.hold.wait(5.0)
            self.log.append(("finish", started.job.seq, threading.current_thread().name))
        finally:
            self.in_hand -= 1
            self.finished.set()

    def supersede(self, older, newest):
        self.log.append(("superseded", tuple(j.seq for j in older), newest))

    def idle(self):
        self._enter()
        self.log.append(("idle",))
        time.sleep(0.002)                         # long enough that a path received meanwhile would overlap
        self.in_hand -= 1

    def failed(self, job, exc):
        self.log.append(("failed", None if job is None else job.seq, str(exc)))
        if self.failing_report:
            raise OSError("the diagnostics publisher is gone")


def wait_for(predicate, timeout=5.0):
    end = time.monotonic() + timeout
    while not predicate():
        assert time.monotonic() < end, "timed out"
        time.sleep(0.001)


@pytest.fixture
def node():
    n = Node()
    yield n
    n.hold.set()
    n.turns.stop()


def steps_of(node, kind):
    return [e for e in node.log if e[0] == kind]


def test_an_idle_node_starts_a_path_where_it_is_received_and_the_worker_finishes_it(node):
    node.turns.receive(b"path 1")
    wait_for(lambda: steps_of(node, "finish"))
    me = threading.current_thread().name
    assert node.log == [("start", 1, me), ("finish", 1, "prrr_planner_worker")]
    with node.turns.lock:
        assert node.turns.received == 1 and not node.turns.planning


def test_paths_received_while_one_is_in_hand_wait_and_only_the_newest_is_planned(node):
    node.hold.clear()                          # path 1 stays in hand (its confirmation waits)
    node.turns.receive(b"1")
    wait_for(lambda: node.in_hand == 1)
    for data in (b"2", b"3", b"4"):
        node.turns.receive(data)
    with node.turns.lock:
        assert node.turns.planning
    assert [e[1] for e in steps_of(node, "start")] == [1]     # nothing else started meanwhile
    node.hold.set()
    wait_for(lambda: len(steps_of(node, "finish")) == 2)
    worker = "prrr_planner_worker"
    assert node.log[1:] == [("finish", 1, worker), ("superseded", (2, 3), 4), ("start", 4, worker),
                            ("finish", 4, worker)]
    assert not node.overlap
    node.turns.receive(b"5")                   # idle again: started on the receiving thread
    wait_for(lambda: len(steps_of(node, "finish")) == 3)
    assert node.log[-2][:2] == ("start", 5) and node.log[-2][2] != worker


def test_a_refused_or_failing_start_ends_its_turn_and_the_next_path_is_served(node):
    node.refuse, node.crash = {1}, {2}
    node.turns.receive(b"1")
    node.turns.receive(b"2")
    node.turns.receive(b"3")
    wait_for(lambda: steps_of(node, "finish"))
    assert steps_of(node, "refused") == [("refused", 1)]
    assert steps_of(node, "failed") == [("failed", 2, "boom")]
    assert [e[1] for e in steps_of(node, "finish")] == [3]
    assert [e[1] for e in steps_of(node, "start")] == [1, 2, 3]   # each started once, none superseded


def test_the_idle_work_runs_while_no_path_comes_and_never_beside_a_path():
    node = Node(idle_period=0.002)
    try:
        wait_for(lambda: len(steps_of(node, "idle")) >= 5)
        for k in range(30):
            node.turns.receive(f"{k}".encode())
            time.sleep(0.001 * (k % 4))
        wait_for(lambda: not node.turns.planning and len(steps_of(node, "finish")) >= 1)
        time.sleep(0.02)
        assert not node.overlap
        received = node.turns.received
        answered = {e[1] for e in node.log if e[0] in ("finish", "refused", "failed")}
        superseded = {s for e in steps_of(node, "superseded") for s in e[1]}
        assert answered | superseded == set(range(1, received + 1))   # every path: one outcome
        assert not answered & superseded
    finally:
        node.turns.stop()


def test_stop_finishes_a_started_path_first():
    node = Node()
    node.hold.clear()
    node.turns.receive(b"1")
    stopper = threading.Thread(target=node.turns.stop, kwargs={"timeout": 5.0})
    stopper.start()
    node.hold.set()
    stopper.join(6.0)
    assert [e[:2] for e in node.log] == [("start", 1), ("finish", 1)]


def test_a_path_that_would_wait_is_started_by_the_worker_not_where_it_is_received(node):
    node.ready = False                         # e.g. no fresh joint state at hand: the receiving thread must not wait
    node.turns.receive(b"1")
    wait_for(lambda: steps_of(node, "finish"))
    assert node.log == [("start", 1, "prrr_planner_worker"), ("finish", 1, "prrr_planner_worker")]


def test_when_reporting_a_failure_fails_too_the_turn_still_ends(node, capsys):
    node.crash, node.failing_report = {1}, True
    node.turns.receive(b"1")                   # nothing escapes into the receiving thread
    node.turns.receive(b"2")
    wait_for(lambda: steps_of(node, "finish"))
    assert [e[:2] for e in node.log] == [("start", 1), ("failed", 1), ("start", 2), ("finish", 2)]
    assert "reporting it failed: OSError" in capsys.readouterr().err


def test_stop_during_a_start_on_the_receiving_thread_still_finishes_that_path():
    node = Node()
    node.start_gate.clear()
    receiver = threading.Thread(target=node.turns.receive, args=(b"1",))
    receiver.start()
    wait_for(lambda: node.in_hand == 1)
    stopper = threading.Thread(target=node.turns.stop, kwargs={"timeout": 5.0})
    stopper.start()
    time.sleep(0.02)                           # the worker has seen the stop before the start ends
    node.start_gate.set()
    receiver.join(5.0)
    stopper.join(6.0)
    assert [e[:2] for e in node.log] == [("start", 1), ("finish", 1)]
