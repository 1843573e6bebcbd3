"""The warnings of one run in a batch, kept with its result instead of on the console.

A sweep runs a thousand simulations, and a controller's warnings (throttled
to one a simulated second a run, :mod:`oac_drake.core.throttled_log`) would
still bury the rest of its log: each run's warnings are collected while it
runs and travel with its result, for the batch to write down
(``sweep``: ``log.txt``) or pass on with the run's name (``compare``).
"""

from __future__ import annotations

import logging
from collections.abc import Iterator
from contextlib import contextmanager

#: The loggers whose warnings a run keeps: the package's own and Drake's.
RUN_LOGGERS = ("oac_drake", "drake")


class _Collect(logging.Handler):
    """Keeps the warnings; hands the lower levels on to the root logger, as propagation would."""

    def __init__(self, messages: list[str]):
        super().__init__(logging.NOTSET)
        self._messages = messages

    def emit(self, record: logging.LogRecord) -> None:
        if record.levelno >= logging.WARNING:
            self._messages.append(f"{record.levelname} {record.name}: {record.getMessage()}")
        else:
            logging.getLogger().handle(record)


@contextmanager
def collected_warnings() -> Iterator[list[str]]:
    """Collects the warnings (and worse) of :data:`RUN_LOGGERS` meanwhile, and holds them back.

    Yields the list the messages are appended to, as "LEVEL logger: message".
    None of them reaches the root logger while it is open; lower levels do.
    """
    messages: list[str] = []
    handler = _Collect(messages)
    loggers = [logging.getLogger(name) for name in RUN_LOGGERS]
    kept = [logger.propagate for logger in loggers]
    for logger in loggers:
        logger.addHandler(handler)
        logger.propagate = False
    try:
        yield messages
    finally:
        for logger, propagate in zip(loggers, kept):
            logger.removeHandler(handler)
            logger.propagate = propagate
