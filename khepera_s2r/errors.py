"""One exception root. The CLI catches ``KheperaError`` once and prints its message on one line
with the subclass's exit code (the table in the README); anything else is a bug, exits 1 and
keeps its traceback. Raise a subclass, never the root itself."""

from __future__ import annotations


class KheperaError(Exception):
    """Root of every error a user can cause or meet (bad files, a lost link, a broken setup)."""

    exit_code = 1


class InputError(KheperaError):
    """A user-supplied file or argument is malformed. ``where`` names the file (or the option),
    ``field`` the part."""

    exit_code = 2

    def __init__(self, where: str, problem: str, field: str | None = None):
        self.where, self.problem, self.field = str(where), problem, field
        loc = f"{self.where}: {field}" if field else self.where
        super().__init__(f"{loc}: {problem}")


class LinkError(KheperaError):
    """The link to the robot (or to a Dask scheduler) failed persistently (silence, garbage, a
    lost port, an unreachable address)."""

    exit_code = 3


class PortLost(LinkError):
    """The port itself went away (the device was unplugged): retrying cannot help."""


class SetupError(KheperaError):
    """The installation cannot do what was asked: the clone's data folders are not found, an
    optional dependency is missing, OpenCV has no video codec."""

    exit_code = 4
