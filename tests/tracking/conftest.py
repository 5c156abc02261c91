"""Small shared fixtures for the tracking tests: a few hand-built throws, made once per session."""

from __future__ import annotations

import pytest

from dvi.data.schema import Scenarios
from tests.tracking.helpers import throw_scenarios


@pytest.fixture(scope="session")
def throws() -> Scenarios:
    return throw_scenarios()
