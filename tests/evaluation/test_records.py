"""Run records: a bad record is named in a few words, the first bad field first."""

from __future__ import annotations

import pytest

from ballcatch.evaluation.campaign import CAMPAIGN_RECORD
from ballcatch.evaluation.fault_campaign import FAULT_RECORD
from ballcatch.evaluation.oracle import ORACLE_RECORD
from ballcatch.evaluation.records import keyed_schema


@pytest.mark.parametrize(
    ("record", "why"),
    [
        ({"index": 1, "throw": {}, "result": {}, "job": "ab", "attempt": 2}, None),
        ({"index": 1, "throw": {}, "error": "Traceback"}, None),
        ([1, 2], "expected a JSON object, got list"),
        ({"index": 1, "throw": {}}, "missing 'result'"),
        ({"throw": {}, "job": 5}, "missing 'index'"),  # the record's own fields first
        ({"index": True, "throw": {}, "result": {}}, "'index': expected int, got True"),
        ({"index": 1.0, "throw": {}, "result": {}}, "'index': expected int, got 1.0"),
        ({"index": 1, "throw": {}, "result": {}, "job": None}, "'job': expected str, got None"),
        ({"index": 1, "throw": {}, "error": 5}, "'error': expected str, got 5"),
        ({"index": 1, "throw": {}, "result": {}, "extra": 1}, "unexpected field 'extra'"),
    ],
)
def test_a_campaign_record_s_first_problem(record, why):
    assert CAMPAIGN_RECORD.problem(record) == why


def test_each_experiment_s_payload_is_checked_unless_the_record_is_an_error():
    verdict = {"index": 0, "catchable": True, "strategy": "moving", "reason": "", "margin": 1}
    assert ORACLE_RECORD.problem(verdict) is None  # an int margin is a number
    assert ORACLE_RECORD.problem({**verdict, "margin": True}) == (
        "'margin': expected int or float, got True"
    )
    assert ORACLE_RECORD.problem({"index": 0, "error": "Traceback"}) is None
    crash = {"key": "none/0", "fault": "none", "index": 0, "outcome": "error", "error": "x",
             "traceback": "Traceback"}  # fmt: skip
    assert FAULT_RECORD.problem(crash) is None
    assert FAULT_RECORD.problem({**crash, "error": None} | {"outcome": "caught"}) == (
        "'error': expected str, got None"
    )
    assert keyed_schema("key", str).problem({"key": "a/0", "anything": 1}) is None
    assert keyed_schema("key", str).problem({"key": 0}) == "'key': expected str, got 0"
