"""Shared fixtures: plant parameters are built once per session (table loading is not free)."""

from __future__ import annotations

import pytest

from sitl.plant import PlantConfig, build_params

# before any test module imports it: the shared checks' asserts explain themselves
pytest.register_assert_rewrite("tests.launch_checks")


@pytest.fixture(scope="session")
def hifi_params():
    return build_params(PlantConfig(aero="hifi"))


@pytest.fixture(scope="session")
def lofi_params():
    return build_params(PlantConfig(aero="lofi"))
