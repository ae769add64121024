"""truth/oracle.py: the lower bound on views searches exhaustively to depth two, then greedily,
and is never slower than a planner on the same episode."""

from __future__ import annotations

from dataclasses import dataclass, field

import pytest

from viewgrasp.truth.oracle import OracleConfig, _search


@dataclass
class FakeSearch:
    """Outcomes by sequence; anything not listed is ``open`` with as many points as its
    length (so greedy picks by ``points``)."""

    outcomes: dict[tuple[int, ...], str]
    points: dict[tuple[int, ...], int] = field(default_factory=dict)
    asked: list[tuple[int, ...]] = field(default_factory=list)

    def run(self, sequence: tuple[int, ...]) -> tuple[str, int]:
        self.asked.append(sequence)
        return self.outcomes.get(sequence, "open"), self.points.get(sequence, len(sequence))


def test_one_view_that_holds_is_found_first() -> None:
    fake = FakeSearch({(2,): "held", (0, 1): "held"})
    assert _search(fake, 4, 10) == (2,)  # type: ignore[arg-type]


def test_every_ordered_pair_is_tried_before_giving_up_at_depth_two() -> None:
    fake = FakeSearch({(3, 1): "held"})
    assert _search(fake, 4, 3) == (3, 1)  # type: ignore[arg-type]
    pairs = {s for s in fake.asked if len(s) == 2}
    assert (1, 3) in pairs and len(pairs) <= 12


def test_a_stop_that_failed_is_a_dead_end() -> None:
    # (0,) stops on a grasp that fails: (0, 1) is never asked even though it would hold.
    fake = FakeSearch({(0,): "failed", (0, 1): "held", (2, 0): "held"})
    assert _search(fake, 3, 10) == (2, 0)  # type: ignore[arg-type]
    assert (0, 1) not in fake.asked


def test_beyond_depth_two_the_sequence_that_saw_most_grows() -> None:
    points = {(1, 2): 50, (2, 1): 10}
    fake = FakeSearch({(1, 2, 0): "held", (2, 1, 0): "held"}, points)
    assert _search(fake, 3, 10) == (1, 2, 0)  # type: ignore[arg-type]
    assert _search(FakeSearch({}), 3, 3) is None  # type: ignore[arg-type]


def test_config_is_validated() -> None:
    from viewgrasp import ConfigError

    with pytest.raises(ConfigError, match="azimuths"):
        OracleConfig(azimuths=0)


def test_the_oracle_is_never_slower_than_the_planners_on_an_episode() -> None:
    from viewgrasp import EpisodeConfig, verify_episode
    from viewgrasp.state_machine import run_episode
    from viewgrasp.truth.oracle import oracle_views

    bound = oracle_views("sugar_box", 4)
    assert bound.reason == "held" and bound.views is not None
    assert bound.candidates == 8 and bound.referee_checks >= 1
    held = {}
    for planner in ("fixed", "grasp_driven"):
        config = EpisodeConfig(object="sugar_box", pose=4, planner=planner)
        result = verify_episode(run_episode(config))
        if result.grasp_verified and result.grasp_lifted:
            held[planner] = result.views
    assert held, "neither planner held: the comparison would be empty"
    assert all(bound.views <= views for views in held.values()), (bound, held)


def test_searching_below_a_witness_gives_the_same_bound_as_the_full_search() -> None:
    """Branch and bound (benchmarks/oracle.py --witnesses): capping the search at a witness's
    views - 1 changes nothing in the least of the two, whatever the outcomes."""
    import itertools
    import random

    rng = random.Random(0)
    n = 4
    sequences = [s for d in (1, 2, 3) for s in itertools.permutations(range(n), d)]
    for _ in range(200):
        outcomes = {s: rng.choice(("held", "failed", "open", "open")) for s in sequences}
        points = {s: rng.randrange(100) for s in sequences}
        full = _search(FakeSearch(outcomes, points), n, 5)  # type: ignore[arg-type]
        full_views = None if full is None else 1 + len(full)
        for witness in range(2, 6):
            capped = _search(FakeSearch(outcomes, points), n, witness - 1)  # type: ignore[arg-type]
            capped_views = witness if capped is None else 1 + len(capped)
            assert capped_views == min(witness, full_views or witness)
