"""The lockstep flight reports stay bit for bit (tests/golden_cases.py says why and how to re-record)."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from golden_cases import CASES, fly

GOLDEN = json.loads((Path(__file__).parent / "golden" / "flight_reports.json").read_text())


def test_every_case_is_recorded():
    assert sorted(GOLDEN) == sorted(CASES)


@pytest.mark.parametrize("name", [pytest.param(n, marks=pytest.mark.slow) if slow else n
                                  for n, (slow, _) in CASES.items()])
def test_flight_report_is_unchanged(name):
    got = fly(name)
    want = GOLDEN[name]
    diff = {k: (want.get(k), got.get(k)) for k in sorted(set(want) | set(got)) if want.get(k) != got.get(k)}
    assert not diff, f"{name}: the flight report changed (recorded, now): {diff}"
