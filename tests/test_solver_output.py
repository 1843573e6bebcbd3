"""Tests of the console quirks module: C stdout silencing and Drake log filters."""

from __future__ import annotations

import ctypes
import logging

from oac_drake.systems.solver_output import (
    DRAKE_LOGGER,
    QP_FAILED_MESSAGE,
    QpFailureCounter,
    drake_messages_dropped,
    silenced_c_stdout,
)


def _c_print(text: str) -> None:
    libc = ctypes.CDLL(None)
    libc.printf(text.encode())


def test_c_stdout_is_silenced_only_inside(capfd):
    _c_print("before\n")
    with silenced_c_stdout():
        _c_print("inside\n")
    _c_print("after\n")
    out = capfd.readouterr().out
    assert "before" in out and "after" in out
    assert "inside" not in out


def test_qp_failure_counter_counts_and_swallows_only_qp_failures(caplog):
    logger = logging.getLogger(DRAKE_LOGGER)
    counter = QpFailureCounter()
    logger.addFilter(counter)
    try:
        with caplog.at_level(logging.WARNING, logger=DRAKE_LOGGER):
            logger.warning(QP_FAILED_MESSAGE + " (infeasible)")
            logger.warning("something else")
    finally:
        logger.removeFilter(counter)
    assert counter.count == 1
    assert [r.getMessage() for r in caplog.records] == ["something else"]


def test_dropped_messages_pass_again_afterwards(caplog):
    logger = logging.getLogger(DRAKE_LOGGER)
    with caplog.at_level(logging.INFO, logger=DRAKE_LOGGER):
        with drake_messages_dropped("Allocating contexts"):
            logger.info("Allocating contexts to support 1 parallel queries")
            logger.info("kept")
        logger.info("Allocating contexts again")
    assert [r.getMessage() for r in caplog.records] == ["kept", "Allocating contexts again"]
