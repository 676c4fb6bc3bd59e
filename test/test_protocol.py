"""The nodes' protocol without ROS: stamp keys, answers encoded and parsed in one place, garbage never raises."""

from __future__ import annotations

import numpy as np
import pytest

from prrr_planner.nodes import protocol
from prrr_planner.nodes.protocol import Answer, Outcome, Unreadable, parse_answer

# What a foreign node may put into a status named like the controller's answer.
GARBAGE = ["soon", "", " ", "1", "1.5", "1.", ".000000001", "-1.000000000", "1.0000000000", "1.00000000",
           "+1.000000000", "1.000000000 ", "\u0661.\u0660" + "\u0660" * 8, "1e9.000000000", "true", "false", "True",
           "\x00", "\u00fc" * 300, "1.000000000.000000000", "nan", "inf", None, 5, 1.5, b"1.000000000", object()]
GOOD = protocol.accepted_values("12.000000034", takes_over_ns=13 * 10**9 + 5, now_ns=12 * 10**9)


def test_stamp_keys_round_trip_exactly():
    for ns in (0, 1, 999_999_999, 1_000_000_000, 1_797_607_141_986_708_957):
        key = protocol.ns_key(ns)
        assert protocol.parse_stamp_key(key) == ns
        assert key == protocol.stamp_key(*divmod(ns, 10**9))
    assert protocol.stamp_key(3, 7) == "3.000000007"


def test_an_answer_reads_back_what_the_controller_wrote():
    answer = parse_answer(GOOD, "accepted 3 waypoints over 0.5 s")
    assert answer == Answer("12.000000034", True, 13 * 10**9 + 5, "accepted 3 waypoints over 0.5 s")
    refused = parse_answer({"state": "idle", **protocol.refused_values("4.000000000")}, "trajectory refused: x")
    assert refused == Answer("4.000000000", False, None, "trajectory refused: x")


def test_statuses_that_answer_no_trajectory_are_not_answers():
    assert parse_answer({"state": "executing", "max_tracking_error_m": "1e-9"}, "executing") is None
    assert parse_answer({}, "") is None
    assert parse_answer({**protocol.refused_values("")}, "garbled header") is None   # answers no stamp of ours


@pytest.mark.parametrize("key", sorted({*GOOD, protocol.REFUSED}))
def test_garbage_in_any_key_never_raises(key):
    for junk in GARBAGE:
        for base in (GOOD, protocol.refused_values("12.000000034")):
            got = parse_answer({**base, key: junk}, "x")
            assert got is None or isinstance(got, Answer | Unreadable), (key, junk, got)
            if isinstance(got, Answer):           # what is read as an answer holds readable values only
                assert protocol.parse_stamp_key(got.trajectory_stamp) is not None
                assert got.accepted == (got.takes_over_ns is not None)


def test_the_reported_crash_is_an_unreadable_status():
    got = parse_answer({**GOOD, protocol.TAKES_OVER_AT: "soon"}, "x")
    assert isinstance(got, Unreadable) and "soon" in got.why


def test_random_values_and_broken_containers_never_raise():
    rng = np.random.default_rng(14)
    alphabet = list("0123456789.-+e \x00\u00fc\u0661") + ["true"]
    keys = [*GOOD, protocol.REFUSED, "state"]
    for _ in range(2000):
        values = {str(rng.choice(keys)): "".join(rng.choice(alphabet, size=int(rng.integers(0, 14))))
                  for _ in range(int(rng.integers(0, 6)))}
        got = parse_answer(values, "x")
        assert got is None or isinstance(got, Answer | Unreadable)

    class Broken(dict):
        def get(self, *args):
            raise RuntimeError("broken")

    assert isinstance(parse_answer(Broken(), "x"), Unreadable)
    assert isinstance(parse_answer(None, "x"), Unreadable)


def test_outcomes_are_encoded_once_with_their_level():
    values = protocol.outcome_values(3, "1.000000000", Outcome.SUPERSEDED, "superseded by path 4")
    assert values == {"path_seq": 3, "path_stamp": "1.000000000", "status": "superseded",
                      "reason": "superseded by path 4"}
    assert [o.level for o in Outcome] == ["ok", "error", "warn", "warn"]
    assert Outcome(values["status"]) is Outcome.SUPERSEDED


def test_answers_keep_the_newest_and_name_only_refusals():
    answers = protocol.Answers(keep=2)
    answers.put(protocol.Answer("1.000000000", False, None, "trajectory refused: x"))
    answers.put(protocol.Answer("2.000000000", True, 5, "accepted"))
    assert answers.refusal("1.000000000") == "trajectory refused: x" and answers.refusal("2.000000000") is None
    answers.put(protocol.Answer("3.000000000", False, None, "trajectory refused: y"))
    assert answers.refusal("1.000000000") is None                      # the oldest is dropped
