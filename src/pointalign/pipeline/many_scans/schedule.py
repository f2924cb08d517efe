"""The order ``register --pairs auto`` registers its candidate pairs in: rounds, each chosen from the
edges found so far, so that a pair the poses can judge is judged before it costs a registration.

A pair that does not overlap is the most expensive kind (RANSAC spends its whole budget, then every
distinct pose goes through fine ICP and the verification before the pair is refused); once the edges
found so far connect its two scans, the poses they give tell whether it can overlap at all
(prediction.py's predicted overlap), for nothing. So each round takes, in the pairs' order:
- a pair whose scans the edges so far connect: registered unless the poses show it apart (then it is
  skipped, kind ``no_predicted_overlap``);
- a pair that would join two groups of scans not yet connected: registered, unless a pair taken earlier in
  this round would already join them (Kruskal's rule on the round): that pair waits for the next round,
  when either the round connected its scans (and the poses judge it) or it is still needed.
Rounds have a fixed size, not the worker count, and depend only on the outcomes of the rounds before, so
the pairs, the edges and every output are the same whatever ``--jobs`` or ``--scheduler``.

When the candidate pairs are done and their edges leave the scans in more than one group, the pairs
outside the candidate list that would join two groups are registered (``bridging_round``), most shared
features first, the same Kruskal rule on each round, until the scans are connected or no such pair is
left: a scan is only reported disconnected when no untried pair could reach it.
"""

from __future__ import annotations

from collections.abc import Callable, Iterator
from typing import Any


class _Groups:
    """Union-find over the scans: which scans the edges (found or assumed) connect."""

    def __init__(self, count: int) -> None:
        self.parent = list(range(count))

    def root(self, i: int) -> int:
        while self.parent[i] != i:
            self.parent[i] = self.parent[self.parent[i]]
            i = self.parent[i]
        return i

    def join(self, a: int, b: int) -> None:
        self.parent[self.root(a)] = self.root(b)

    def copy(self) -> _Groups:
        other = _Groups(0)
        other.parent = list(self.parent)
        return other


def adaptive_rounds(
    count: int,
    jobs: list[Any],
    outcomes: list[Any],
    size: int,
    judge: Callable[[int], bool],
) -> Iterator[list[int]]:
    """Yield rounds of at most ``size`` job indices to register; the caller puts each round's outcomes in
    ``outcomes`` (by job index) before asking for the next. ``judge(i)``: is job ``i``, whose scans the
    edges so far connect, still worth registering (False: it has been given its skipped outcome)."""
    pending = list(range(len(jobs)))
    while pending:
        found = groups_of(count, outcomes)
        assumed = found.copy()
        batch: list[int] = []
        later: list[int] = []
        for i in pending:
            source, target = jobs[i].source, jobs[i].target
            if len(batch) == size:
                later.append(i)
            elif found.root(source) == found.root(target):
                if judge(i):
                    batch.append(i)
            elif assumed.root(source) == assumed.root(target):
                later.append(i)  # a pair of this round may connect them: judged by the poses next round
            else:
                assumed.join(source, target)
                batch.append(i)
        pending = later
        if batch:
            yield batch


def groups_of(count: int, outcomes: list[Any]) -> _Groups:
    """The scans the outcomes' edges connect."""
    found = _Groups(count)
    for outcome in outcomes:
        if outcome is not None and outcome.edge is not None:
            found.join(outcome.source, outcome.target)
    return found


def bridging_round(
    count: int,
    outcomes: list[Any],
    untried: list[tuple[int, int]],
    score: Callable[[tuple[int, int]], float],
    size: int,
) -> list[tuple[int, int]]:
    """The next round of bridging pairs: of the untried pairs whose scans the edges so far leave in two
    groups, best ``score`` first (ties: in ``untried``'s order), at most ``size``, and only one for each
    join of groups (Kruskal's rule on the round: the second best waits until the best has failed). Empty:
    the edges connect every scan, or no untried pair could join two groups."""
    found = groups_of(count, outcomes)
    bridges = [p for p in untried if found.root(p[0]) != found.root(p[1])]
    ranked = sorted(range(len(bridges)), key=lambda k: (-score(bridges[k]), k))
    assumed = found.copy()
    batch: list[tuple[int, int]] = []
    for k in ranked:
        source, target = bridges[k]
        if len(batch) == size:
            break
        if assumed.root(source) != assumed.root(target):
            assumed.join(source, target)
            batch.append(bridges[k])
    return batch
