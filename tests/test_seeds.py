"""Per-profile seeds: the compiled draws of spawned children are numpy's own (SeedSequence and
PCG64), for ints, sequences of ints, grandchildren and a Generator spawned from for real."""
import numpy as np
import pytest

from deburr_lab.seeds import Seeds, profile_seeds


def _draws(gen):
    return np.asarray(gen.bit_generator.random_raw(2), dtype=np.uint64) & np.uint64(0xFFFFFFFF)


@pytest.mark.parametrize("rng", [0, 5, 2**40 + 3, 2**70 + 1, [7, 9]])
def test_spawned_children_draw_what_numpy_draws(rng):
    n = 40
    seeds = Seeds.spawned(rng, n)
    want = np.array([_draws(g) for g in np.random.default_rng(rng).spawn(n)], dtype=np.int64)
    np.testing.assert_array_equal(seeds.kernel_pairs(np.arange(n)), want)
    np.testing.assert_array_equal(seeds.kernel_pairs([3, 17, 5]), want[[3, 17, 5]])
    child = np.random.default_rng(rng).spawn(n)[6]
    assert seeds.rng(6).bit_generator.random_raw() == child.bit_generator.random_raw()


def test_split_gives_each_profiles_children():
    """A plan: region k of profile i seeded with default_rng(child i).spawn(R)[k]."""
    parts = Seeds.spawned(4, 6).split(3)
    for i, g in enumerate(np.random.default_rng(4).spawn(6)):
        kids = g.spawn(3)
        for k in range(3):
            np.testing.assert_array_equal(parts[k].kernel_pairs([i])[0], _draws(kids[k]))


def test_a_generator_is_spawned_from_for_real():
    gen = np.random.default_rng(9)
    seeds = Seeds.spawned(gen, 3)
    again = np.random.default_rng(9).spawn(3)
    np.testing.assert_array_equal(seeds.kernel_pairs([1])[0], _draws(again[1]))
    # its count of children moved on, as Generator.spawn's does
    assert gen.bit_generator.seed_seq.n_children_spawned == 3


def test_a_built_child_goes_on_from_its_draws():
    seeds = Seeds.spawned(2, 4)
    gen = seeds.rng(1)
    first = gen.bit_generator.random_raw()          # (what a model selection would draw)
    ref = np.random.default_rng(2).spawn(4)[1]
    assert first == ref.bit_generator.random_raw()
    np.testing.assert_array_equal(seeds.kernel_pairs([1])[0], _draws(ref))


def test_int_seeds_seed_both_fits_alike():
    ints = profile_seeds(3, 5)
    np.testing.assert_array_equal(ints, np.random.default_rng(3).integers(0, 2**32, size=5))
    pairs = Seeds.ints(ints).kernel_pairs(np.arange(5))
    np.testing.assert_array_equal(pairs[:, 0], ints % 2**32)
    np.testing.assert_array_equal(pairs[:, 0], pairs[:, 1])
