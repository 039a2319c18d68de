"""User-facing errors and their exit codes (no Click here: ``cli.py`` maps them to exits).

A user mistake (bad config, bad path, wrong or damaged store) is a ``UsageError`` and exits 2;
a run that could not produce its result on valid input is a ``RunError`` and exits 1. The CLI
prints ``Error: <message>`` as one line on stderr, never a traceback.
"""


class JamcliError(Exception):
    """Base of jamcli's user-facing errors; ``exit_code`` is the process exit status."""

    exit_code = 1

    def __init__(self, message):
        super().__init__(message)
        self.message = str(message)

    def format_message(self):
        return self.message

    def __str__(self):
        return self.message


class UsageError(JamcliError):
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
    """A missing, foreign, incompatible or damaged store."""


class RunError(JamcliError):
    """A run that failed (no result could be produced): exit code 1."""

    exit_code = 1
