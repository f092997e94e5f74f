"""Blind Color Matching configurations: the count of 192, the rule, the split, inference (pure, no pybullet)."""

import itertools

import pytest

from pomdp_plan_bench.envs.bcm import configurations as cfg
from pomdp_plan_bench.errors import InvalidEnvArgument


def test_exactly_192_configurations_all_distinct():
    configs = cfg.enumerate_configurations()
    assert len(configs) == cfg.N_CONFIGURATIONS == 192
    assert len({c.contents for c in configs}) == 192


def test_count_by_brute_force_over_720_layouts():
    # Independent of Configuration: every assignment of 6 distinct items (3 cubes, 3 tiles) to spots.
    valid = 0
    for perm in itertools.permutations(range(6)):  # perm[item] = spot; items 0..2 cubes r,g,b, 3..5 tiles r,g,b
        cube_spot, tile_spot = perm[:3], perm[3:]
        if all((cube_spot[c] - tile_spot[c]) % 6 not in (1, 5) for c in range(3)):
            valid += 1
    assert valid == 192


def test_rule_holds_and_every_spot_is_used_once():
    for c in cfg.enumerate_configurations():
        assert sorted(c.cube_spots + c.tile_spots) == list(range(6))
        assert sorted(c.cube_colors) == sorted(c.tile_colors) == [0, 1, 2]
        for spot, color in zip(c.cube_spots, c.cube_colors):
            assert not cfg.adjacent(spot, c.tile_spot_of(color))


def test_invalid_layout_is_rejected():
    # cube red at spot 0, red tile at spot 1: neighbours
    bad = cfg.Configuration((0, 2, 4), (0, 1, 2), (1, 3, 5), (0, 1, 2))
    assert not bad.is_valid()


def test_splits_disjoint_fixed_sizes_and_cover_everything():
    train, test, every = (cfg.split_indices(s) for s in ("train", "test", "all"))
    assert (len(train), len(test), len(every)) == (160, 32, 192)
    assert not set(train) & set(test)
    assert set(train) | set(test) == set(every) == set(range(192))
    assert cfg.split_indices("test") == test  # fixed across calls


def test_bad_split_names_the_choices():
    with pytest.raises(InvalidEnvArgument, match="'train'"):
        cfg.split_indices("validation")


def test_appendix_d_inference_alternate_tiles_settle_every_cube():
    # Tiles blue, green, red seen on spots 0, 2, 4: each cube (on 1, 3, 5) neighbours two tiles,
    # so its colour is the third one's and nothing else needs exploring.
    facts = {0: 3 + 2, 2: 3 + 1, 4: 3 + 0}
    idx = cfg.consistent_indices(facts)
    assert len(idx) == 1
    moves = cfg.determined_moves(idx)
    assert moves == ((1, 4), (3, 0), (5, 2))  # each cube to the tile across the hexagon
    config = cfg.enumerate_configurations()[int(idx[0])]
    assert config.cube_colors == (0, 2, 1)  # red across from spot 4's red tile, and so on


def test_inference_narrows_monotonically_and_spots_stop_being_informative():
    config = cfg.enumerate_configurations()[37]
    facts = {}
    idx = cfg.consistent_indices(facts)
    assert len(cfg.informative_spots(idx)) == 6
    for spot in range(6):
        facts[spot] = config.contents[spot]
        new = cfg.consistent_indices(facts, idx)
        assert set(new) <= set(idx) and 37 in new
        idx = new
    assert list(idx) == [37]
    assert cfg.determined_moves(idx) == config.moves
    assert cfg.informative_spots(idx) == []
