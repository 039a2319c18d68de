"""User-facing errors and their exit codes.

A user mistake (bad config, bad path, wrong store) is a ``UsageError`` and exits 2; a run that
could not produce its result is a ``RunError`` and exits 1. Both print one clear message, never
a traceback.
"""

import click


class UsageError(click.ClickException):
    """Bad configuration, option or input path: exit code 2."""

    exit_code = 2


class ConfigError(UsageError):
    """One or more configuration problems, each naming its key path."""

    def __init__(self, problems):
        self.problems = list(problems)
        if len(self.problems) == 1:
            msg = f"invalid configuration: {self.problems[0]}"
        else:
            msg = "invalid configuration:\n  " + "\n  ".join(self.problems)
        super().__init__(msg)


class StoreError(UsageError):
    """A missing, foreign or incompatible store."""


class RunError(click.ClickException):
    """A run that failed (no result could be produced): exit code 1."""

    exit_code = 1
