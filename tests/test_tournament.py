"""Swiss tournament (docs/tournament.md): pairing rule, points, errors, save/restore."""
import json

import numpy as np
import pytest

from shape_grading.study import designs
from shape_grading.study.tournament import MalformedChoice, SwissTournament, TournamentError

NAMES = [f"obj_kind{k}_{lvl}" for k in range(7) for lvl in range(1, 5)]


def play(t, rng, quality=None):
    """Judge every pending pair until complete: random winners, or the higher ``quality``."""
    while not t.complete:
        a, b = t.pending()[0]
        if quality is None:
            winner = (a, b)[rng.integers(2)]
        else:
            winner = a if quality[a] > quality[b] else b
        t.record((a, b), winner)
    return t


def expected_order(stimuli, seed, points, previous):
    """Independent statement of docs/tournament.md: round 1 a seeded permutation; later rounds ordered by
    (points, position in the previous order) — an explicit tie-break, not a stable sort."""
    if previous is None:
        return [stimuli[i] for i in np.random.default_rng(seed).permutation(len(stimuli))]
    index = {m: i for i, m in enumerate(previous)}
    return sorted(previous, key=lambda m: (points[m], index[m]))


@pytest.mark.parametrize("seed", [0, 1, 7, 12345])
def test_complete_session_points_0_to_6_summing_to_84(seed):
    t = play(SwissTournament(NAMES, seed=seed), np.random.default_rng(seed))
    assert t.complete and t.round == 7 and t.pairs() == [] and t.pending() == []
    values = list(t.points.values())
    assert len(values) == 28 and all(0 <= v <= 6 for v in values)
    assert sum(values) == 84
    assert len(t.history) == 84


@pytest.mark.parametrize("seed", [0, 3, 99])
def test_every_round_pairs_adjacent_meshes_of_the_points_order(seed):
    rng = np.random.default_rng(seed + 1000)
    t = SwissTournament(NAMES, seed=seed)
    points = {m: 0 for m in NAMES}
    order = None
    for rnd in range(1, 7):
        assert t.round == rnd
        order = expected_order(NAMES, seed, points, order)
        assert t.pairs() == [(order[i], order[i + 1]) for i in range(0, 28, 2)]
        # pairs are adjacent in the low-to-high points order
        flat = [m for p in t.pairs() for m in p]
        assert [points[m] for m in flat] == sorted(points[m] for m in flat)
        # judge the round's pairs in a shuffled order: the next round must not depend on it
        pairs = t.pairs()
        for k in rng.permutation(len(pairs)):
            a, b = pairs[k]
            winner = (a, b)[rng.integers(2)]
            t.record((b, a) if rng.integers(2) else (a, b), winner)
            points[winner] += 1
        assert t.points == points
    assert t.complete


def test_round_one_order_is_seeded():
    a, b, c = (SwissTournament(NAMES, seed=s).pairs() for s in (5, 5, 6))
    assert a == b and a != c


def test_odd_count_gives_the_last_mesh_a_bye():
    names = NAMES[:5]
    t = SwissTournament(names, rounds=4, seed=2)
    rng = np.random.default_rng(0)
    byes = []
    while not t.complete:
        bye = t.bye()
        assert bye == t.order[-1]
        assert bye not in {m for p in t.pairs() for m in p}
        byes.append((bye, t.points[bye]))
        rnd = t.round
        while t.round == rnd:
            a, b = t.pending()[0]
            t.record((a, b), (a, b)[rng.integers(2)])
        assert t.points[bye] == byes[-1][1]  # a bye earns nothing
    assert len(byes) == 4 and sum(t.points.values()) == 4 * 2


def test_either_orientation_names_the_same_pair():
    t = SwissTournament(NAMES, seed=0)
    a, b = t.pairs()[0]
    t.record((b, a), b)
    assert t.history == [(1, a, b, b)]
    assert (a, b) not in t.pending()
    with pytest.raises(TournamentError, match="already judged"):
        t.record((a, b), a)


def _state(t):
    return json.dumps(t.to_dict(), sort_keys=True)


def test_invalid_choices_are_refused_and_change_nothing():
    t = SwissTournament(NAMES, seed=4)
    a, b = t.pairs()[0]
    c, d = t.pairs()[1]
    t.record((a, b), a)
    before = _state(t)
    cases = [
        (((a, b), b), "already judged"),
        (((a, c), a), "not a pair of round 1"),
        (((c, d), a), "not in the pair"),
        (((c, "nope"), c), "unknown mesh 'nope'"),
        (((c, d), "nope"), "unknown mesh 'nope'"),
        (((c,), c), "two mesh names"),
        (((c, c), c), "not a pair of round 1"),
    ]
    for (pair, winner), message in cases:
        with pytest.raises(TournamentError, match=message):
            t.record(pair, winner)
        assert _state(t) == before
    # what is no choice at all (the study answers 400) against what the state refuses (409)
    for (pair, winner), message in cases:
        malformed = message.startswith(("not in the pair", "unknown mesh", "two mesh names"))
        with pytest.raises(TournamentError) as refused:
            t.check(pair, winner)
        assert isinstance(refused.value, MalformedChoice) == malformed, message
    # a round-1 pair is refused once round 2 has started
    play_round = list(t.pending())
    for p, q in play_round:
        t.record((p, q), p)
    assert t.round == 2
    before = _state(t)
    with pytest.raises(TournamentError, match="not a pair of round 2"):
        t.record((c, d), c)
    assert _state(t) == before


def test_complete_tournament_refuses_more_choices():
    t = play(SwissTournament(NAMES[:4], rounds=2, seed=0), np.random.default_rng(0))
    before = _state(t)
    with pytest.raises(TournamentError, match="complete"):
        t.record((NAMES[0], NAMES[1]), NAMES[0])
    assert _state(t) == before


def test_state_round_trips_at_every_step():
    rng = np.random.default_rng(8)
    t = SwissTournament(NAMES, seed=8)
    while True:
        copy = SwissTournament.from_dict(json.loads(json.dumps(t.to_dict())))
        assert _state(copy) == _state(t)
        assert copy.pending() == t.pending() and copy.round == t.round
        if t.complete:
            break
        a, b = t.pending()[-1]
        t.record((a, b), (a, b)[rng.integers(2)])
    assert copy.complete and copy.points == t.points


def test_tampered_state_is_refused():
    t = SwissTournament(NAMES, seed=1)
    a, b = t.pairs()[0]
    t.record((a, b), a)
    d = t.to_dict()
    d["points"][a] = 5
    with pytest.raises(TournamentError, match="disagrees"):
        SwissTournament.from_dict(d)
    d = t.to_dict()
    d["history"][0][0] = 2
    with pytest.raises(TournamentError, match="round 2"):
        SwissTournament.from_dict(d)
    with pytest.raises(TournamentError, match="format"):
        SwissTournament.from_dict({"stimuli": NAMES})


@pytest.mark.parametrize("stimuli, rounds, seed, message", [
    (["a"], 6, 0, "at least 2"),
    (["a", "b", "a"], 6, 0, "duplicate stimuli: a"),
    (["a", ""], 6, 0, "non-empty strings"),
    (["a", "b"], 0, 0, "rounds"),
    (["a", "b"], 6, -1, "seed"),
])
def test_bad_construction_is_refused(stimuli, rounds, seed, message):
    with pytest.raises(TournamentError, match=message):
        SwissTournament(stimuli, rounds=rounds, seed=seed)


def test_noiseless_choices_rank_by_quality():
    quality = {m: i for i, m in enumerate(NAMES)}
    t = play(SwissTournament(NAMES, seed=3), None, quality)
    # the best mesh wins all 6 rounds, the worst loses them all
    assert t.points[NAMES[-1]] == 6 and t.points[NAMES[0]] == 0


@pytest.mark.parametrize("design", designs.DESIGNS)
def test_each_round_accepts_exactly_its_own_pairs(design):
    """Every design: a round's pairs are accepted in either orientation (and returned in the
    round's), the previous round's other pairs are refused once the round has moved on, and
    the session ends after the design's budget of choices."""
    t = designs.get(design).Session(NAMES, rounds=6, seed=3)
    rng, previous = np.random.default_rng(0), []
    while not t.complete:
        current = t.pairs()
        keys = {frozenset(p) for p in current}
        for a, b in previous:
            if frozenset((a, b)) not in keys:
                with pytest.raises(TournamentError, match="is not a pair of round"):
                    t.check((a, b), a)
        assert [t.check((b, a), b) for a, b in current] == current
        for pair in current:
            assert t.next_pair() == t.pending()[0] == pair  # the first pair not judged yet
            t.record(pair, pair[rng.integers(2)])
        previous = current
    assert len(t.history) == designs.budget(len(NAMES), 6) and t.pairs() == []
    assert t.next_pair() is None
    with pytest.raises(TournamentError, match="complete"):
        t.check(previous[0], previous[0][0])


@pytest.mark.parametrize("design", designs.DESIGNS)
def test_a_copy_is_independent_and_continues_alike(design):
    """Choices recorded into a copy (mid-round, then across rounds) leave the original as it was;
    the same choices then give both the same state."""
    t = designs.get(design).Session(NAMES, rounds=6, seed=5)
    rng = np.random.default_rng(1)
    for _ in range(20):   # into round 2, part-way
        pair = t.pending()[0]
        t.record(pair, pair[rng.integers(2)])
    before = t.to_dict()
    twin = t.copy()
    assert type(twin) is type(t) and twin.to_dict() == before
    choices = []
    while not twin.complete:
        pair = twin.pending()[0]
        choices.append((pair, pair[rng.integers(2)]))
        twin.record(*choices[-1])
    assert t.to_dict() == before and t.pending() == designs.get(design).Session.from_dict(
        before).pending()
    for pair, winner in choices:
        t.record(pair, winner)
    assert t.to_dict() == twin.to_dict()


def test_a_registered_design_is_served_stored_and_simulated(tmp_path):
    """designs.register: a design of one's own (here the random pairing under another name) is
    listed with the others, starts and replays sessions in the judgment store, and plays."""
    from shape_grading.errors import ShapeGradingError
    from shape_grading.study.designs import random as random_design
    from shape_grading.study.store import JudgmentStore

    class Mirror(random_design.Session):
        design = "mirror"

    saved = dict(designs.DESIGNS)
    try:
        designs.register("mirror", session=Mirror, play=random_design.play,
                         summary="random pairs, registered under another name")
        with pytest.raises(ShapeGradingError, match="'swiss' is already registered"):
            designs.register("swiss", session=Mirror, play=random_design.play, summary="x")
        assert "mirror" in designs.DESIGNS and designs.get("mirror").Session is Mirror
        store = JudgmentStore(tmp_path / "j.sqlite")
        subject = store.add_subject(label="s")
        sid = store.start_session(subject, "bunny", NAMES, seed=4, design="mirror")
        rng = np.random.default_rng(2)
        for _ in range(30):
            pair = store.tournament(sid).pending()[0]
            store.record(sid, pair, pair[rng.integers(2)])
        fresh = JudgmentStore(tmp_path / "j.sqlite").tournament(sid)   # replayed from disk
        assert type(fresh) is Mirror and fresh.to_dict() == store.tournament(sid).to_dict()
        counts = designs.get("mirror").play(np.arange(len(NAMES), dtype=float), 0.5, [1, 2], 6,
                                            np.random.default_rng(0))
        assert counts.shape == (2, len(NAMES), len(NAMES))
        assert counts.sum() == 2 * designs.budget(len(NAMES), 6)
    finally:
        designs.DESIGNS.clear()
        designs.DESIGNS.update(saved)
