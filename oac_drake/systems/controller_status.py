"""Status codes shared by the controllers' ``status`` output ports."""

from __future__ import annotations

from enum import IntEnum


class ControllerStatus(IntEnum):
    """What a controller is doing; the first entry of its ``status`` port."""

    #: Tracking, every active constraint has a row.
    OK = 0
    #: More than r constraints active; the r most violated are kept ("closest").
    OVERLOADED = 1
    #: More than r constraints active under "abort": the arm is held.
    ABORTED = 2
    #: A non-finite input arrived: the arm is held.
    FAULT = 3
    #: (QP) tracking was relaxed to keep the obstacle constraints.
    RELAXED = 4
    #: (QP) the solver failed; a damped stop is applied.
    SOLVER_FAILED = 5
    #: (QP) no acceleration within the joint and torque limits keeps every
    #: obstacle barrier: the barriers were relaxed by the least amount the
    #: limits allow, and tracking is kept as far as that permits.
    BARRIERS_RELAXED = 6
    #: A joint moves faster than its velocity limit. Tracking goes on. What
    #: slows joints (``adaptive``'s speed governor, the velocity bounds of
    #: ``qp`` and ``potential``) acts on the commanded motion, and a
    #: disturbance (a contact, a payload, a lag) can still carry a joint
    #: past its limit; the log names what did not hold it. A worse status of
    #: the same step is reported in its place.
    OVERSPEED = 7
