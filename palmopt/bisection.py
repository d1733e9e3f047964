"""Bisection judged in batches: the midpoints several halvings of an interval may visit, so that one
vectorised call can judge them all and the walk down them picks exactly the points, and ends in
exactly the bracket, that bisection one point at a time would (:mod:`palmopt.friction_held`'s held
intervals, :mod:`palmopt.impact`'s release points)."""

from __future__ import annotations


def midpoint_tree(a: float, b: float, levels: int) -> list[float]:
    """The midpoints bisection of [a, b] may visit in ``levels`` halvings, in heap order, each
    computed as bisection computes it (0.5 * (lo + hi) of its own bracket).

    >>> midpoint_tree(0.0, 1.0, 2)
    [0.5, 0.25, 0.75]
    """
    brackets = [(a, b)]
    tree: list[float] = []
    for _ in range(levels):
        nxt = []
        for lo, hi in brackets:
            m = 0.5 * (lo + hi)
            tree.append(m)
            nxt += [(lo, m), (m, hi)]  # held at m: the bracket moves to [m, hi]; else to [lo, m]
        brackets = nxt
    return tree
