"""The test tiers of tests/conftest.py: each test carries exactly one of unit, integration, docs."""

import subprocess

import pytest

TIERS = ("unit", "integration", "docs")


def test_a_plain_test_is_in_the_unit_tier(request: pytest.FixtureRequest) -> None:
    assert [t for t in TIERS if request.node.get_closest_marker(t)] == ["unit"]


@pytest.mark.integration
def test_a_marked_test_is_in_the_integration_tier_only(request: pytest.FixtureRequest) -> None:
    assert [t for t in TIERS if request.node.get_closest_marker(t)] == ["integration"]


def test_a_test_that_starts_a_process_is_integration(request: pytest.FixtureRequest) -> None:
    assert [t for t in TIERS if request.node.get_closest_marker(t)] == ["integration"]
    assert subprocess.run(["true"], check=False).returncode == 0
