"""A count of a ``register`` run's calls of the two-cloud pipeline, for the tests of which pairs pay the feature
search (pipeline/many_scans/edges/pair.py)."""

from pointalign.pipeline.many_scans.edges import pair as pair_module


def count_feature_searches(monkeypatch) -> list[bool]:
    """Each call of the pair's two-cloud pipeline: True when it ran the feature search (no start pose)."""
    calls: list[bool] = []
    original = pair_module.pair_registration

    def counted(*args, **kwargs):
        init = kwargs.get("init", args[5] if len(args) > 5 else None)
        calls.append(init is None)
        return original(*args, **kwargs)

    monkeypatch.setattr(pair_module, "pair_registration", counted)
    return calls
