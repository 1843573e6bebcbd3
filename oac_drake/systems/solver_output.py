"""What Drake's DiffIK, its OSQP and its collision checker print, kept off the console.

Three outputs would otherwise reach a user's terminal from a 1 kHz loop:
OSQP's C code prints "Polishing not needed - no active set detected at
optimal point" on stdout at most DiffIK solves, whatever the verbosity
setting (:func:`silenced_c_stdout`); DiffIK logs a "QP failed to solve"
warning at every step its QP fails, which the controller reports on its
status port instead (:class:`QpFailureCounter`); and the
SceneGraphCollisionChecker logs "Allocating contexts ..." when it is built
(:func:`drake_messages_dropped`). Drake's C++ log reaches Python's
``logging`` module as the logger "drake", so the latter two are logging
filters.
"""

from __future__ import annotations

import ctypes
import logging
import os
from collections.abc import Iterator
from contextlib import contextmanager

#: Name of the Python logger that Drake's C++ log messages go to.
DRAKE_LOGGER = "drake"

#: Start of the warning Drake logs when the DiffIK QP fails (it then outputs zeros).
QP_FAILED_MESSAGE = "QP failed to solve"

_LIBC = None
_DEVNULL_FD: int | None = None


def _flush_c_stdio() -> None:
    global _LIBC
    if _LIBC is None:
        _LIBC = ctypes.CDLL(None)
    _LIBC.fflush(None)


def _devnull_fd() -> int:
    # Opened once and kept: the silencer runs every control step.
    global _DEVNULL_FD
    if _DEVNULL_FD is None:
        _DEVNULL_FD = os.open(os.devnull, os.O_WRONLY)
    return _DEVNULL_FD


@contextmanager
def silenced_c_stdout() -> Iterator[None]:
    """Sends what C code prints to file descriptor 1 to /dev/null meanwhile.

    C stdio is flushed before and after, so output written before the block
    is not lost and output written in it is not shown later. If the
    descriptors cannot be juggled (no fd 1, no libc), nothing is silenced.
    """
    try:
        _flush_c_stdio()
        saved = os.dup(1)
    except (OSError, AttributeError):
        yield
        return
    try:
        os.dup2(_devnull_fd(), 1)
    except OSError:
        os.close(saved)
        yield
        return
    try:
        yield
    finally:
        _flush_c_stdio()
        os.dup2(saved, 1)
        os.close(saved)


class QpFailureCounter(logging.Filter):
    """Counts (and swallows) DiffIK's "QP failed" warnings while attached.

    Attach it to the :data:`DRAKE_LOGGER` logger around a DiffIK evaluation
    only, so that no other message is swallowed; :attr:`count` holds the
    warnings seen since it was last set to 0.
    """

    def __init__(self):
        super().__init__()
        self.count = 0

    def filter(self, record: logging.LogRecord) -> bool:
        if str(record.getMessage()).startswith(QP_FAILED_MESSAGE):
            self.count += 1
            return False
        return True


class _DropMessages(logging.Filter):
    def __init__(self, prefix: str):
        super().__init__()
        self._prefix = prefix

    def filter(self, record: logging.LogRecord) -> bool:
        return not str(record.getMessage()).startswith(self._prefix)


@contextmanager
def drake_messages_dropped(prefix: str) -> Iterator[None]:
    """Drops Drake log messages starting with ``prefix`` meanwhile.

    Args:
        prefix: start of the messages to drop; every other message passes.
    """
    logger = logging.getLogger(DRAKE_LOGGER)
    dropped = _DropMessages(prefix)
    logger.addFilter(dropped)
    try:
        yield
    finally:
        logger.removeFilter(dropped)
