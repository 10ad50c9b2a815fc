"""Safe settings of the steering, shared by the cycle and every robot interface.

Pure math, no numpy: the robot links (``cobot3d.hw``) import it too.
"""

from __future__ import annotations

import math

__all__ = ["lock_setting"]


def lock_setting(current: tuple[float, float, float]) -> tuple[float, float, float]:
    """The maximally inconsistent wheel setting nearest ``current``.

    |δ| = |c1c2c3 + s1s2s3| reaches its maximum 1 (σ_min(N) = 1 for the thesis's
    orthonormal CVT axes) exactly when every φ_i ≡ 0 (mod π) or every φ_i ≡ π/2
    (mod π); of the two families, the one needing the smaller largest turn is chosen,
    each wheel to its nearest representative (φ and φ + π are the same setting).
    """
    best: tuple[float, float, float] | None = None
    best_turn = math.inf
    for base in (0.0, 0.5 * math.pi):
        target = tuple(base + math.pi * math.floor((p - base) / math.pi + 0.5) for p in current)
        turn = max(abs(a - b) for a, b in zip(target, current, strict=True))
        if turn < best_turn:
            best, best_turn = (target[0], target[1], target[2]), turn
    assert best is not None
    return best
