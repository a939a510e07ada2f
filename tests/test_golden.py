"""The lockstep flight reports stay bit for bit (tests/golden_cases.py says why and how to re-record)."""

from __future__ import annotations

import pytest

from golden_cases import CASES, CHECKED_ELSEWHERE, diff, fly, golden


def test_every_case_is_recorded():
    assert sorted(golden()) == sorted(CASES)


@pytest.mark.parametrize("name", [pytest.param(n, marks=pytest.mark.slow) if slow or n in CHECKED_ELSEWHERE else n
                                  for n, (slow, _) in CASES.items()])
def test_flight_report_is_unchanged(name):
    d = diff(name, fly(name))
    assert not d, f"{name}: the flight report changed (recorded, now): {d}"
