"""Every bundled example plans and verifies bit-identically to the recorded digests (issue 13:
the layout changes, the behaviour does not).  A difference names the example and the document."""

from __future__ import annotations

import json

import pytest

from tests._golden import DIGESTS, EXAMPLES, example_digests, plan_digest

RECORDED = json.loads(DIGESTS.read_text())


def test_every_example_is_recorded():
    assert sorted(RECORDED) == sorted(p.name for p in EXAMPLES.glob("*.yaml"))


@pytest.mark.parametrize("name", sorted(RECORDED))
def test_example_plan_and_report_are_unchanged(name, tmp_path):
    got = example_digests(EXAMPLES / name, tmp_path)
    assert got["plan"] == RECORDED[name]["plan"], f"{name}: the plan changed"
    assert got["verify"] == RECORDED[name]["verify"], f"{name}: the verify report changed"


def test_the_digest_sees_one_ulp():
    plan = {"vehicles": [{"t_s": [0.0, 0.1]}], "planning": {"cpu_s": 1.0, "steps": 2}}
    moved = {"vehicles": [{"t_s": [0.0, 0.1 + 1.4e-17]}], "planning": {"cpu_s": 9.0, "steps": 2}}
    timing_only = {"vehicles": [{"t_s": [0.0, 0.1]}], "planning": {"cpu_s": 9.0, "steps": 2}}
    assert plan_digest(plan) != plan_digest(moved)
    assert plan_digest(plan) == plan_digest(timing_only)
