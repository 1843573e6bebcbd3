"""The warning of a controller whose settings ask for rows its constraint input cannot give."""

from __future__ import annotations

import logging

from oac_drake.core.evaluation import ActiveConstraints


def warn_if_rows_missing(log: logging.Logger, name: str, asked: str, active: ActiveConstraints):
    """Logs that the rows ``asked`` for cannot come, when ``active`` says it has none of them.

    A constraint system with rows of the arm's own gives every row's kind
    (``kinds``, never None); without them, or with the input unconnected,
    the settings that ask for them do nothing.

    Args:
        log: the controller's log.
        name: the controller's name.
        asked: the rows its settings ask for ("joint-limit rows", ...).
        active: its ``active_constraints`` input at initialization.
    """
    if active.kinds is None:
        log.warning(
            "%s: its settings ask for %s, but its active_constraints input offers none "
            "(a constraint system built without extra_rows, an arm with no such rows, "
            "or no input): those settings do nothing. A diagram of one's own gives the "
            "constraint system extra_rows=adaptive_arm_limit_sources(config, arm, "
            "scene_graph) (qp_arm_limit_sources for the QP)",
            name,
            asked,
        )
