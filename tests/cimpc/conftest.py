"""Shared references for the CI-MPC tests (generated once per session; about a second)."""

import pytest

from quadcal.cimpc import refgen
from quadcal.cimpc.reference import Reference


@pytest.fixture(scope="session")
def trot() -> Reference:
    return refgen.trot_reference()


@pytest.fixture(scope="session")
def stand() -> Reference:
    return refgen.stand_reference()


@pytest.fixture(scope="session")
def box_climb() -> Reference:
    return refgen.box_climb_reference()
