"""The one error root of dvi. The CLI shows any `DviError` as one red line and exits non-zero."""

from __future__ import annotations


class DviError(Exception):
    """Base of every error dvi raises on purpose. `exit_code` is what the CLI returns."""

    exit_code = 1


class InputError(DviError):
    """Bad user input: a malformed number, an out-of-range option, an unknown name."""

    exit_code = 2


class ArtifactError(DviError):
    """An artifact that is missing, of the wrong schema, incomplete or stale."""

    exit_code = 2


class OutputExistsError(DviError):
    """The output exists and `--force` was not given."""

    exit_code = 2


class PlanningError(DviError):
    """No plan exists (start in collision, goal unreachable, graph disconnected)."""

    exit_code = 3


class NotBuiltError(DviError):
    """A stage that is registered but not implemented yet."""

    exit_code = 2
