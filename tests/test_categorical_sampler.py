"""The categorical inner sampler (mutation and crossover of argmax-encoded plans)."""

import numpy as np
import pytest

import lap3
from lap3.optimizers.lap3 import LaP3Config
from lap3.samplers import CategoricalSampler, LeafContext
from lap3.space import Space


def onehot(seqs, k, scale=1.0):
    seqs = np.asarray(seqs)
    X = np.zeros((len(seqs), seqs.shape[1], k))
    for i, s in enumerate(seqs):
        X[i, np.arange(seqs.shape[1]), s] = scale
    return X.reshape(len(seqs), -1)


def ctx(X, util):
    return LeafContext(key=(0,), epoch=1, indices=np.arange(len(X)), X=np.asarray(X, float),
                       utility=np.asarray(util, float), region=None)


def sampler(L, k, seed=0, **kw):
    return CategoricalSampler(Space.gaussian(0.0, 1.0, dim=L * k), np.random.default_rng(seed), k, **kw)


def test_one_mutation_changes_exactly_one_position_of_the_leaf_best():
    L, k = 10, 4
    rng = np.random.default_rng(1)
    S = rng.integers(0, k, (6, L))
    X = rng.normal(size=(6, L * k))
    S = X.reshape(6, L, k).argmax(axis=2)
    s = sampler(L, k, mutation_rate=1.0, crossover=0.0)  # one position, forced
    C, tok = s.propose(ctx(X, [0, 5, 1, 2, 3, 4]), 50)
    assert tok == [None] * 50
    got = s.sequences(C)
    best = S[1]
    diff = got != best
    assert np.all(diff.sum(axis=1) == 1)  # exactly one position moved, to another choice
    # the mutated row is the parent's row with two entries swapped (same values, new argmax)
    R, P = C.reshape(50, L, k), X[1].reshape(L, k)
    for i in range(50):
        t = int(np.flatnonzero(diff[i])[0])
        np.testing.assert_array_equal(np.sort(R[i, t]), np.sort(P[t]))
        np.testing.assert_array_equal(np.delete(R[i], t, axis=0), np.delete(P, t, axis=0))


def test_crossover_takes_each_position_from_one_of_two_parents():
    L, k = 40, 6
    S = np.array([[0] * L, [1] * L, [2] * L, [3] * L])
    X = onehot(S, k)
    s = sampler(L, k, seed=3, mutation_rate=1.0, crossover=1.0, top_k=2)
    C, _ = s.propose(ctx(X, [9.0, 8.0, 1.0, 0.0]), 30)  # parents: rows 0 and 1 only
    got = s.sequences(C)
    off = np.isin(got, [0, 1], invert=True).sum(axis=1)
    assert np.all(off <= 1)  # all from the two parents but the one mutated position
    frac_second = (got == 1).mean()
    assert 0.35 < frac_second < 0.65  # uniform crossover: about half from each
    # without crossover every child is the best plus one change
    s0 = sampler(L, k, seed=3, mutation_rate=1.0, crossover=0.0)
    assert np.all((s0.sequences(s0.propose(ctx(X, [9.0, 8.0, 1.0, 0.0]), 30)[0]) != 0).sum(axis=1) == 1)


def test_mutation_rate_is_the_mean_number_of_changes():
    L, k = 45, 46
    X = onehot(np.zeros((1, L), int), k)
    s = sampler(L, k, seed=5, mutation_rate=3.0, crossover=0.0)
    got = s.sequences(s.propose(ctx(X, [0.0]), 2000)[0])
    n = (got != 0).sum(axis=1)
    # one position, plus each of the other 44 with probability 2/44: mean 3, variance 44 p (1 - p)
    assert n.min() >= 1 and abs(n.mean() - 3.0) < 4 * np.sqrt(44 * (2 / 44) * (42 / 44) / 2000)


def test_seen_sequences_are_not_proposed_again():
    L, k = 2, 2  # four sequences in all
    S = np.array([[0, 0], [0, 1], [1, 0]])
    for seed in range(20):
        s = sampler(L, k, seed=seed, mutation_rate=1.5, crossover=0.0)  # one or two changes
        C, _ = s.propose(ctx(onehot(S, k), [3.0, 1.0, 0.0]), 1)
        np.testing.assert_array_equal(s.sequences(C), [[1, 1]])  # the one not yet seen


def test_ties_in_a_row_still_move_the_argmax():
    L, k = 3, 5
    X = np.zeros((1, L * k))  # all-zero rows: argmax 0 everywhere, swaps alone change nothing
    s = sampler(L, k, seed=2, mutation_rate=1.0, crossover=0.0)
    got = s.sequences(s.propose(ctx(X, [0.0]), 20)[0])
    assert np.all((got != 0).sum(axis=1) == 1)


def test_config_checks_categories():
    with pytest.raises(ValueError, match="categories"):
        LaP3Config(sampler="categorical")
    with pytest.raises(ValueError, match="categories"):
        LaP3Config(categories=4)
    with pytest.raises(ValueError, match="crossover"):
        LaP3Config(sampler="categorical", categories=4, crossover=1.5)
    with pytest.raises(ValueError, match="shift"):
        LaP3Config(sampler="categorical", categories=4, shift=-0.1)
    with pytest.raises(ValueError, match="categories"):
        lap3.minimize(lambda x: float(np.sum(x**2)), (-1, 1), 10, dim=10, method="lap3",
                      sampler="categorical", categories=4)


def _matches(target, k):
    L = len(target)

    def f(X):
        S = np.asarray(X).reshape(len(X), L, k).argmax(axis=2)
        return -(S == target).sum(axis=1).astype(float)  # minimised: minus the matches

    return f


def test_lap3_with_the_categorical_sampler_beats_random_search_with_twice_the_budget():
    L, k, budget = 20, 6, 120
    lap, rs = [], []
    for seed in range(12):
        target = np.random.default_rng(100 + seed).integers(0, k, L)
        f = _matches(target, k)
        opts = dict(n_init=10, repartition_every=10, sampler="categorical", categories=k, cp=0.5)
        lap.append(lap3.minimize(f, None, budget, x0=np.zeros(L * k), method="lap3", seed=seed,
                                 vectorized=True, batch_size=4, **opts).fun)
        rs.append(lap3.minimize(f, None, 2 * budget, x0=np.zeros(L * k), method="random", seed=seed,
                                vectorized=True, batch_size=4).fun)
    # measured: 11.6 of 20 positions against 8.6 (s.e. 0.3 each); 9.5 with the cmaes sampler
    assert np.mean(lap) < np.mean(rs) - 2.0, (np.mean(lap), np.mean(rs))


def test_same_seed_same_result():
    target = np.arange(8) % 3
    f = _matches(target, 3)
    runs = [lap3.minimize(f, None, 40, x0=np.zeros(24), method="lap3", seed=7, vectorized=True, n_init=5,
                          repartition_every=5, sampler="categorical", categories=3) for _ in range(2)]
    np.testing.assert_array_equal(runs[0].x, runs[1].x)
    assert runs[0].fun == runs[1].fun


def test_lengler_schedule_changes_more_positions_early():
    L, k = 45, 46
    rng = np.random.default_rng(0)
    X = rng.normal(size=(10, L * k))
    s = sampler(L, k, seed=1, mutation_rate=2.0, crossover=0.0, schedule="lengler")
    s.propose(ctx(X, np.arange(10.0)), 0)  # the leaf's 10 sequences are now seen
    assert s.rate() == pytest.approx(45 * 1.54468 * np.log(10) / 10)  # 16.0 positions
    got = s.sequences(s.propose(ctx(X, np.arange(10.0)), 1)[0])
    assert (got != s.sequences(X[9:])).sum() >= 5
    for _ in range(300):  # late in a run the floor mutation_rate takes over
        s._seen.add(rng.integers(0, k, L).tobytes())
    assert s.rate() == 2.0
    with pytest.raises(ValueError, match="mutation_schedule"):
        sampler(L, k, schedule="fast")


def test_a_planner_gives_the_sampler_its_rows():
    def evaluate(state, seqs):
        return -np.abs(np.asarray(seqs)).sum(axis=(1, 2)), None

    p = lap3.Planner("lap3", horizon=5, action_dim=3, evaluate=evaluate, budget=20,
                     sampler="categorical", n_init=5)
    assert p.new_optimizer().config.categories == 3  # one row of 3 logits per step
    with pytest.raises(ValueError, match="action_corr"):
        lap3.Planner("lap3", horizon=5, action_dim=3, evaluate=evaluate, budget=20,
                     sampler="categorical", action_corr=0.9)


def test_shift_moves_one_row_and_the_rows_between_by_one():
    L, k = 6, 7
    s = sampler(L, k)
    for src, dst, want in ((1, 4, [0, 2, 3, 4, 1, 5]), (4, 1, [0, 4, 1, 2, 3, 5]),
                           (0, 5, [1, 2, 3, 4, 5, 0]), (5, 0, [5, 0, 1, 2, 3, 4])):
        seq = np.arange(L)
        x = onehot([seq], k, scale=2.0)[0] + np.repeat(np.arange(L), k) * 0.01  # rows told apart
        rows_before = x.reshape(L, k).copy()
        s.shift_rows(x, seq, src, dst)
        assert seq.tolist() == want
        np.testing.assert_array_equal(x.reshape(L, k), rows_before[want])  # logits move with it


def test_shift_probability_one_gives_only_shifts_of_the_leaf_best():
    L, k = 8, 5
    rng = np.random.default_rng(4)
    X = rng.normal(size=(4, L * k))
    S = X.reshape(4, L, k).argmax(axis=2)
    s = sampler(L, k, seed=2, mutation_rate=1.0, crossover=0.0, shift=1.0)
    C, _ = s.propose(ctx(X, [0.0, 3.0, 1.0, 2.0]), 40)
    best = S[1]
    shifts = set()  # every sequence one shift of the leaf's best can give, by brute force
    for a in range(L):
        for b in range(L):
            if a != b:
                order = list(range(L))
                order.insert(b, order.pop(a))
                shifts.add(tuple(best[order]))
    got = s.sequences(C)
    assert all(tuple(g) in shifts for g in got)
    # repeats are redrawn: 40 candidates reach every one of the (here 27) distinct shifts
    assert len(shifts) < 40 and {tuple(g) for g in got} == shifts
    # rows keep their logits: each candidate's rows are the parent's rows, reordered
    P = X[1].reshape(L, k)
    for c in C.reshape(40, L, k):
        assert sorted(map(tuple, c)) == sorted(map(tuple, P))


def test_suffix_keeps_a_prefix_of_the_leaf_best_and_redraws_every_row_after_it():
    L, k, n = 12, 5, 400
    X = np.random.default_rng(4).normal(size=(3, L * k))
    s = sampler(L, k, seed=5, crossover=0.0, suffix=1.0)
    C, _ = s.propose(ctx(X, [0.0, 3.0, 1.0]), n)  # parent: row 1
    R, P = C.reshape(n, L, k), X[1].reshape(L, k)
    same = np.all(R == P, axis=2)  # (n, L): row left exactly as the parent's
    cuts = np.argmin(same, axis=1)  # the first row that was touched
    for i in range(n):
        assert same[i, : cuts[i]].all()
        # every row from the cut on is a permutation of the parent's row (a prior draw again)
        np.testing.assert_array_equal(np.sort(R[i, cuts[i]:], axis=1), np.sort(P[cuts[i]:], axis=1))
    # the cut is uniform over the positions (a permuted row may equal its parent by chance, so
    # the first touched row is at or after it): early and late cuts both occur
    assert (cuts == 0).mean() > 0.03 and (cuts >= L - 3).mean() > 0.1
    # far more positions change than point mutations' two: about half the plan on average
    changed = (s.sequences(C) != s.sequences(X[1:2])).sum(axis=1)
    assert 0.25 * L < changed.mean() < 0.6 * L


def test_suffix_zero_gives_point_mutations_only():
    L, k = 30, 4
    X = np.random.default_rng(6).normal(size=(2, L * k))
    s = sampler(L, k, seed=1, crossover=0.0, mutation_rate=1.0, suffix=0.0)
    C, _ = s.propose(ctx(X, [1.0, 0.0]), 100)
    assert np.all((s.sequences(C) != s.sequences(X[:1])).sum(axis=1) == 1)


def test_config_checks_suffix():
    with pytest.raises(ValueError, match="suffix"):
        LaP3Config(sampler="categorical", categories=4, suffix=1.5)


def test_suffix_candidates_are_new_sequences():
    L, k = 4, 2  # 16 sequences in all: repeats would be likely without the seen check
    X = np.random.default_rng(2).normal(size=(1, L * k))
    s = sampler(L, k, seed=3, crossover=0.0, suffix=1.0)
    C, _ = s.propose(ctx(X, [0.0]), 10)
    seqs = {tuple(q) for q in s.sequences(np.vstack([X, C]))}
    assert len(seqs) == 11


def test_lap3_passes_suffix_to_its_sampler():
    def evaluate(state, seqs):
        return -np.abs(np.asarray(seqs)).sum(axis=(1, 2)), None

    p = lap3.Planner("lap3", horizon=5, action_dim=3, evaluate=evaluate, budget=20,
                     sampler="categorical", n_init=5, suffix=0.7)
    assert p.new_optimizer().sampler.suffix == 0.7
