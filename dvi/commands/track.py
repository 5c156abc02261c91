"""`dvi track`: not built yet."""

from __future__ import annotations

from dvi.commands._common import stage
from dvi.errors import NotBuiltError


@stage
def main() -> None:
    """Not built yet."""
    raise NotBuiltError("dvi track is not built yet")
