"""The project's own error type: bad input is reported, never a traceback."""

from __future__ import annotations


class SpacegenError(Exception):
    """A problem with user input, reported to the user as one clear message.

    ``problems`` holds one line per problem; ``str(err)`` joins them.
    """

    def __init__(self, problems: str | list[str]):
        self.problems = [problems] if isinstance(problems, str) else list(problems)
        super().__init__("\n".join(self.problems))


class ModelError(SpacegenError):
    """A model file that cannot be loaded: every line names file, item and field."""
