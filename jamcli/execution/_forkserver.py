"""Imported first by the fork server of the local worker pool (``tasks._pool``) as it starts:
it ignores Ctrl-C from now on (the fork server would from the end of its preloading, and its
workers inherit it: Ctrl-C is the driver's to handle) and ends with the jamcli process that
started it, so that its workers, which end with it in turn, never outlive a killed driver
(``tasks.die_with_parent``)."""

import signal

signal.signal(signal.SIGINT, signal.SIG_IGN)

from .tasks import die_with_parent  # noqa: E402 - after the signal is ignored

die_with_parent()
