"""The rounds ``register --pairs auto`` registers its pairs in (pipeline/many_scans/schedule.py)."""

from types import SimpleNamespace

from pointalign.pipeline.many_scans.schedule import adaptive_rounds

PAIRS = [(1, 0), (2, 1), (2, 0), (3, 2), (3, 0)]


def _run(found_edges: set[tuple[int, int]], size: int = 6, keep: bool = True):
    """The rounds, with an edge for each pair in ``found_edges``; ``judge`` records the pairs it saw."""
    jobs = [SimpleNamespace(source=s, target=t) for s, t in PAIRS]
    outcomes: list = [None] * len(jobs)
    judged: list[int] = []

    def judge(i: int) -> bool:
        judged.append(i)
        if not keep:
            outcomes[i] = SimpleNamespace(source=jobs[i].source, target=jobs[i].target, edge=None)
        return keep

    rounds = []
    for batch in adaptive_rounds(4, jobs, outcomes, size, judge):
        rounds.append(batch)
        for i in batch:
            edge = object() if PAIRS[i] in found_edges else None
            outcomes[i] = SimpleNamespace(source=PAIRS[i][0], target=PAIRS[i][1], edge=edge)
    return rounds, judged


def test_a_pair_the_round_already_connects_waits_for_the_poses():
    rounds, judged = _run(set(PAIRS))
    # (2, 0) and (3, 0) would close a loop over pairs of the first round: they wait, then are judged
    assert rounds == [[0, 1, 3], [2, 4]] and judged == [2, 4]
    rounds, judged = _run(set(PAIRS), keep=False)  # judged apart by the poses: never registered
    assert rounds == [[0, 1, 3]] and judged == [2, 4]


def test_a_pair_is_still_registered_when_the_pairs_before_it_failed():
    rounds, judged = _run({(1, 0), (3, 2), (2, 0)})  # (2, 1) is no edge: (2, 0) must join 2 to 0 itself
    assert rounds == [[0, 1, 3], [2], [4]] and judged == [4]  # and (3, 0) waits for it, then is judged
    rounds, judged = _run({(1, 0), (3, 2)})  # (2, 0) fails too: (3, 0) is registered, not judged
    assert rounds == [[0, 1, 3], [2], [4]] and judged == []


def test_rounds_have_at_most_their_size():
    rounds, _ = _run(set(PAIRS), size=2)
    assert rounds == [[0, 1], [2, 3], [4]]


def test_bridging_pairs_best_first_one_per_join_of_groups():
    from pointalign.pipeline.many_scans.schedule import bridging_round

    edges = [SimpleNamespace(source=1, target=0, edge=object()), SimpleNamespace(source=3, target=2, edge=object())]
    untried = [(2, 0), (3, 1), (2, 1), (4, 0)]
    scores = {(2, 0): 0.1, (3, 1): 0.3, (2, 1): 0.2, (4, 0): 0.05}
    # groups {0, 1}, {2, 3}, {4}: the best pair joining the first two, then 4's only pair
    assert bridging_round(5, edges, untried, scores.__getitem__, 6) == [(3, 1), (4, 0)]
    assert bridging_round(5, edges, untried, scores.__getitem__, 1) == [(3, 1)]
    failed = [*edges, SimpleNamespace(source=3, target=1, edge=None)]  # the best failed: the next best
    assert bridging_round(5, failed, untried[:1] + untried[2:], scores.__getitem__, 6) == [(2, 1), (4, 0)]
    joined = [
        *edges,
        SimpleNamespace(source=2, target=1, edge=object()),
        SimpleNamespace(source=4, target=0, edge=object()),
    ]
    assert bridging_round(5, joined, untried, scores.__getitem__, 6) == []  # connected: nothing to bridge
