"""An OSQP problem that is set up once and re-solved every control step.

``osqp.OSQP.update`` and ``solve`` wrap the compiled solver in Python that a
1 kHz loop pays for on every step: constants looked up by name, a derivative
cache refreshed, an info namespace built from every field. In the loop that
is about as much as the solve itself. This calls the compiled solver object
behind the wrapper directly when it has the interface this was written
against (osqp 1.x), and goes through the public wrapper otherwise.
"""

from __future__ import annotations

import numpy as np
import osqp

from oac_drake.errors import InvalidInputError

_EXTENSION_METHODS = ("update_data_vec", "update_data_mat", "solve", "warm_start")


class OsqpProblem:
    """``osqp.OSQP`` set up with the given data and settings.

    Args: as ``osqp.OSQP.setup`` (``lower``, ``upper``: its l and u).
    """

    def __init__(self, P, q, A, lower, upper, **settings):
        self._wrapper = osqp.OSQP()
        self._wrapper.setup(P, q, A, lower, upper, **settings)
        self._infinity = float(osqp.constant("OSQP_INFTY"))
        solver = getattr(self._wrapper, "_solver", None)
        usable = all(callable(getattr(solver, name, None)) for name in _EXTENSION_METHODS)
        #: The compiled solver, or None if this osqp lays it out differently.
        self.extension = solver if usable else None

    def update(self, q=None, lower=None, upper=None, Px=None, Ax=None, clipped=False) -> None:
        """New vectors and matrix values (same sparsity); None keeps the old ones.

        ``clipped``: ``lower`` and ``upper`` are already within OSQP's infinity.
        """
        solver = self.extension
        if solver is None:
            given = {"q": q, "l": lower, "u": upper, "Px": Px, "Ax": Ax}
            if lower is not None and upper is not None and np.any(lower > upper):
                raise InvalidInputError("OSQP refused the new q, l or u (l > u somewhere)")
            self._wrapper.update(**{k: v for k, v in given.items() if v is not None})
            return
        # OSQP's infinity stands for +-inf, as the wrapper does.
        if lower is not None and not clipped:
            lower = np.maximum(lower, -self._infinity)
        if upper is not None and not clipped:
            upper = np.minimum(upper, self._infinity)
        # A refused update leaves the old data in place: solving that would
        # answer a different problem, so a refusal is an error here.
        if q is not None or lower is not None or upper is not None:
            if solver.update_data_vec(q, lower, upper) != 0:
                raise InvalidInputError(
                    "OSQP refused the new q, l or u (l > u somewhere, or wrong sizes)"
                )
        if (Px is not None or Ax is not None) and solver.update_data_mat(Px, None, Ax, None) != 0:
            raise InvalidInputError("OSQP refused the new P or A values (wrong sizes)")

    def solve(self) -> tuple[int, int, np.ndarray, np.ndarray]:
        """Solves; returns (OSQP status value, iterations, primal x, dual y) (copies)."""
        solver = self.extension
        if solver is None:
            result = self._wrapper.solve(raise_error=False)
            info = result.info
            return int(info.status_val), int(info.iter), np.array(result.x), np.array(result.y)
        solver.solve()
        info, solution = solver.info, solver.solution
        # The extension hands out a new array at each read: copies already.
        return int(info.status_val), int(info.iter), solution.x, solution.y

    def warm_start(self, x=None, y=None) -> None:
        self._wrapper.warm_start(x=x, y=y)
