"""The tracking tests' throws (built directly, no generator), shared with the tuning tests."""

from __future__ import annotations

import pytest

from dvi.data.schema import Scenarios
from tests.tracking.helpers import throw_scenarios


@pytest.fixture(scope="session")
def throws() -> Scenarios:
    return throw_scenarios()
