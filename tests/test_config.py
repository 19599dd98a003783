import numpy as np
import pytest

from swarmgpt.config import EXAMPLE_CONFIG, config_from_dict, grid_layout, load_config
from swarmgpt.errors import ConfigError


def test_defaults_are_crazyflie_and_fit_the_arena():
    cfg = load_config()
    assert cfg.n_drones == 10
    # The separation the paper flew: 0.25 m side by side, 0.6 m one above the other.
    assert cfg.radii == (0.125, 0.125, 0.3)
    np.testing.assert_allclose(cfg.theta, [0.25, 0.25, 0.6])
    assert cfg.limits.v_max == pytest.approx(1.73)
    assert np.all(cfg.positions >= cfg.arena.lo) and np.all(cfg.positions <= cfg.arena.hi)


def test_example_config_parses_to_what_it_says(tmp_path):
    path = tmp_path / "swarm.toml"
    path.write_text(EXAMPLE_CONFIG)
    cfg = load_config(path)
    assert cfg.n_drones == 3
    assert cfg.arena.min == (-3.0, -3.0, 0.0) and cfg.arena.max == (3.0, 3.0, 2.5)
    np.testing.assert_allclose(cfg.positions[1], [0.6, 0.0, 1.0])
    # Ground spots below the start layout, 2 cm above the floor; the choreography keeps 0.1 m up.
    np.testing.assert_allclose(cfg.ground[1], [0.6, 0.0, 0.02])
    assert cfg.flight_arena.min == (-3.0, -3.0, 0.1)


@pytest.mark.parametrize("n", [1, 10, 50, 200, 500])
def test_arena_grows_with_the_swarm(n):
    cfg = load_config(drones=n)
    assert cfg.n_drones == n
    xy = cfg.positions[:, :2]
    assert np.all(xy - cfg.arena.lo[:2] >= 1.5 - 1e-9)
    assert np.all(cfg.arena.hi[:2] - xy >= 1.5 - 1e-9)
    assert cfg.arena.size[2] >= 2.4


def test_grid_layout_keeps_spacing():
    pos = grid_layout(7, spacing=0.8)
    d = np.linalg.norm(pos[:, None] - pos[None], axis=-1) + np.eye(7) * 99
    assert d.min() == pytest.approx(0.8)


@pytest.mark.parametrize("data, message", [
    ({"swarm": {"positions": [[0, 0, 1], [0.2, 0, 1]]}}, "drones 0 and 1 start 0.200 m apart"),
    ({"swarm": {"positions": [[0, 0, 1], [0, 0, 1.5]]}}, "drones 0 and 1 start 0.500 m apart"),
    ({"envelope": {"radii": [0.1, 0.1, 0.3], "pairwise": [0.2, 0.2, 0.6]}}, "gives both radii and pairwise"),
    ({"swarm": {"positions": [[9, 0, 1]]}, "arena": {"min": [-3, -3, 0.1], "max": [3, 3, 2.5]}},
     "drone 0 starts at [9.0, 0.0, 1.0], outside the arena"),
    ({"swarm": {"drones": 0}}, "need at least one drone"),
    ({"swarm": {"positions": []}}, "non-empty list"),
    ({"swarm": {"positions": [[0, 0]]}}, "swarm.positions[0]: expected three finite numbers"),
    ({"arena": {"min": [0, 0, 0], "max": [1, -1, 1]}}, "must exceed arena.min"),
    ({"limits": {"v_max": -1}}, "limits.v_max: must be a positive number"),
    ({"limits": {"thrust_max_g": 0.9}}, "must bracket hover"),
    ({"swarm": {"speed": 3}}, "unknown key(s) ['speed'] in [swarm]"),
    ({"room": {}}, "unknown table [room]"),
    ({"swarm": {"positions": [[0, 0, 1], [0, 0.6, 1]], "ground": [[0, 0, 0.02]]}}, "swarm.ground must list one"),
    ({"swarm": {"positions": [[0, 0, 1], [0, 0, 2]]}}, "drones 0 and 1 stand on the ground 0.000 m apart"),
    ({"swarm": {"positions": [[0, 0, 1], [1, 0, 1]], "ground": [[0, 0, 1.5], [1, 0, 0]]}},
     "drone 0 starts at height 1.000 m, not above its ground spot"),
    ({"filter": {"horizon": 0}}, "filter.horizon must be a positive integer"),
])
def test_impossible_configs_are_named(data, message):
    with pytest.raises(ConfigError) as err:
        config_from_dict(data, source="swarm.toml")
    assert message in str(err.value)
    assert str(err.value).startswith("swarm.toml")


def test_malformed_and_missing_files(tmp_path):
    bad = tmp_path / "bad.toml"
    bad.write_text("[swarm\npositions = 3")
    with pytest.raises(ConfigError, match="not valid TOML"):
        load_config(bad)
    with pytest.raises(ConfigError, match="no such file"):
        load_config(tmp_path / "missing.toml")


def test_round_trip_through_dict_is_exact():
    cfg = load_config(drones=13)
    again = config_from_dict(cfg.to_dict())
    assert again == cfg
    np.testing.assert_array_equal(again.positions, cfg.positions)


def test_a_pairwise_envelope_is_twice_the_radii():
    cfg = config_from_dict({"envelope": {"pairwise": [0.25, 0.25, 0.6]}})
    assert cfg.radii == (0.125, 0.125, 0.3)


def test_drones_with_a_config_keeps_its_positions_or_says_both_numbers(tmp_path):
    path = tmp_path / "swarm.toml"
    path.write_text("[swarm]\npositions = [[0, 0, 1], [1, 0, 1], [0, 1, 1]]\n")
    same = load_config(path, drones=3)
    np.testing.assert_array_equal(same.positions, [[0, 0, 1], [1, 0, 1], [0, 1, 1]])
    with pytest.raises(ConfigError) as err:
        load_config(path, drones=8)
    assert "--drones 8" in str(err.value) and "lists 3 positions" in str(err.value)
    path.write_text("[swarm]\ndrones = 4\n")
    with pytest.raises(ConfigError, match="--drones 5 but .* sets swarm.drones = 4"):
        load_config(path, drones=5)
    path.write_text("[limits]\nv_max = 1.0\n")  # no size in the file: --drones decides
    assert load_config(path, drones=6).n_drones == 6
