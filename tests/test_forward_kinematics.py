"""SerialChainKinematics shared between threads: no call sees another's scratch."""

import sys
import threading

import numpy as np


def test_concurrent_calls_each_get_their_own_pose(arm):
    forward = arm.forward
    rng = np.random.default_rng(3)
    configurations = rng.uniform(-2.0, 2.0, size=(2, 7))
    expected = [forward.poses(q).copy() for q in configurations]
    wrong = []

    def work(index):
        q = configurations[index]
        for _ in range(3000):
            if not np.array_equal(forward.poses(q), expected[index]):
                wrong.append(index)
                return

    interval = sys.getswitchinterval()
    sys.setswitchinterval(1e-6)  # switch threads as often as the interpreter can
    try:
        threads = [threading.Thread(target=work, args=(i,)) for i in range(2)]
        for thread in threads:
            thread.start()
        for thread in threads:
            thread.join()
    finally:
        sys.setswitchinterval(interval)
    assert not wrong


def test_a_short_q_is_refused_not_broadcast(arm):
    import pytest

    from oac_drake.errors import InvalidInputError

    with pytest.raises(InvalidInputError, match="7 joint values"):
        arm.forward.chain_points(np.array([0.3]))
