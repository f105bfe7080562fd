"""ODGConfig validation: every bad value is refused with an error naming the field and the value."""

import math

import pytest

import odg_env
from odg_env import PRESETS, ODGConfig
from odg_env.config import make_config
from odg_env.eval.runner import evaluate


@pytest.mark.parametrize(
    ("field", "value"),
    [
        ("n_defenders", 0),
        ("n_defenders", -2),
        ("n_attackers", 0),
        ("max_cycles", 0),
        ("max_cycles", -5),
        ("agent_radius", 0.0),
        ("agent_radius", -0.1),
        ("agent_radius", (0.05, 0.0)),
        ("agent_radius", math.nan),
        ("agent_radius", math.inf),
        ("mass", 0.0),
        ("mass", (1.0, -1.0)),
        ("max_force", math.nan),
        ("max_speed", 0.0),
        ("dt", 0.0),
        ("dt", -0.1),
        ("dt", math.nan),
        ("damping", 1.0),
        ("damping", -0.1),
        ("damping", math.inf),
        ("target_radius", 0.0),
        ("target_radius", math.inf),
        ("contact_force", -1.0),
        ("contact_margin", 0.0),
        ("canvas", 0.0),
        ("target_position", (math.nan, 0.0)),
        ("sentinel", (-1.0, math.inf)),
        ("target_hit_reward", math.nan),
        ("intercept_penalty", math.inf),
        ("crash_mode", "explode"),
        ("crash_mode", "Freeze"),
        ("crash_pairs", ("defender-target",)),
    ],
)
def test_bad_values_raise_value_error_naming_field_and_value(field, value):
    with pytest.raises(ValueError) as err:
        ODGConfig(**{field: value})
    message = str(err.value)
    assert field in message
    assert repr(value) in message or str(value) in message


@pytest.mark.parametrize(
    ("field", "value"),
    [
        ("n_defenders", 2.5),
        ("n_defenders", "3"),
        ("n_attackers", True),
        ("dt", "0.1"),
        ("agent_radius", (0.05, 0.05, 0.05)),
        ("agent_radius", "big"),
        ("alive_flags", 1),
        ("random_target", "yes"),
        ("target_position", 0.0),
    ],
)
def test_wrong_types_raise_type_error(field, value):
    with pytest.raises(TypeError, match=field):
        ODGConfig(**{field: value})


def test_unknown_keyword_is_a_type_error_listing_it():
    # Python's convention for an unexpected keyword, which wrappers (TorchRL's GymEnv retrying without
    # frameskip) match on.
    with pytest.raises(TypeError, match="unexpected keyword argument 'n_defender'"):
        ODGConfig.from_kwargs(n_defender=3)
    with pytest.raises(TypeError, match="wind"):
        odg_env.parallel_env(wind=1.0)
    with pytest.raises(TypeError, match="unexpected keyword argument 'frameskip'"):
        odg_env.ODGTeamEnv(frameskip=4)
    with pytest.raises(TypeError, match="'a', 'b'"):
        ODGConfig.from_kwargs(b=1, a=2)


@pytest.mark.parametrize(
    ("field", "value"),
    [
        ("agent_radius", 1e300),  # used to overflow squaring the radius
        ("canvas", 1e-300),  # used to divide by a zero canvas area
        ("mass", 5e-324),  # dt / mass is infinite: NaN observations
        ("dt", 1e300),
        ("target_position", (1e39, 0.0)),  # infinite in float32
        ("sentinel", (0.0, -1e39)),
        ("target_hit_reward", 1e308),  # reward terms summed to infinity
        ("defender_collision_penalty", -1e308),
        ("max_speed", (1.0, 1e30)),
        ("contact_margin", 1e-300),
        ("contact_force", 1e300),
        ("max_force", 1e-300),
        ("n_defenders", 10**6),
        ("max_cycles", 10**12),
        ("mass", 10**400),  # an int no float can hold
    ],
)
def test_values_outside_the_documented_ranges_are_refused(field, value):
    with pytest.raises(ValueError, match=field):
        ODGConfig(**{field: value})


def test_the_range_bounds_themselves_are_accepted_and_documented():
    from odg_env.config import COUNT_RANGES, RANGES

    doc = ODGConfig.__doc__ or ""
    # Room for the largest radii, and small agents for the smallest canvas.
    room = {"agent_radius": {"canvas": 1e4}, "target_radius": {"canvas": 1e4}}
    room["canvas"] = {"agent_radius": 1e-4, "target_radius": 1e-4}
    for field, (lo, hi) in RANGES.items():
        assert f"``{field}``" in doc
        values = [(hi, -hi), (lo, lo)] if field in ("target_position", "sentinel") else [lo, hi]
        for v in values:
            assert getattr(ODGConfig(**{field: v}, **room.get(field, {})), field) in (v, (v, v))
    for field, (lo, hi) in COUNT_RANGES.items():
        assert lo <= hi
        assert f"``{field}``" in doc
        assert getattr(ODGConfig(**{field: lo}), field) == lo
    assert ODGConfig(max_cycles=COUNT_RANGES["max_cycles"][1]).max_cycles == 1_000_000


@pytest.mark.parametrize(
    ("kwargs", "field"),
    [
        ({"preset": ["3v3"]}, "preset"),
        ({"preset": 3}, "preset"),
        ({"crash_mode": 1}, "crash_mode"),
        ({"crash_pairs": [["defender-attacker"]]}, "crash_pairs"),
        ({"crash_pairs": 5}, "crash_pairs"),
        ({"sentinel": "ab"}, "sentinel"),
        ({"target_position": (1.0, "0")}, "target_position"),
        ({"mass": (1.0, None)}, "mass"),
        ({"dt": None}, "dt"),
        ({"max_cycles": 2.0}, "max_cycles"),
    ],
)
def test_wrong_types_through_from_kwargs_raise_type_error_naming_the_field(kwargs, field):
    with pytest.raises(TypeError, match=field):
        ODGConfig.from_kwargs(**kwargs)


def test_unknown_preset_and_conflicting_preset():
    with pytest.raises(ValueError, match="9v9"):
        ODGConfig.from_kwargs(preset="9v9")
    with pytest.raises(ValueError, match="n_attackers"):
        ODGConfig.from_kwargs(preset="3v4", n_attackers=5)


@pytest.mark.parametrize("name", sorted(PRESETS))
def test_presets_match_table_2(name):
    table2 = {"3v3": (3, 3), "3v4": (3, 4), "3v5": (3, 5), "4v3": (4, 3)}
    c = ODGConfig.from_kwargs(preset=name)
    assert (c.n_defenders, c.n_attackers) == table2[name]


def test_overcrowded_canvas_is_refused():
    with pytest.raises(ValueError, match="canvas"):
        ODGConfig(n_defenders=50, n_attackers=50, agent_radius=0.15)


def test_per_team_values_are_normalised_to_pairs():
    c = ODGConfig(agent_radius=0.07, max_speed=(1.3, 1.0))
    assert c.agent_radius == (0.07, 0.07)
    assert c.max_speed == (1.3, 1.0)


def test_config_is_frozen_and_replace_revalidates():
    c = ODGConfig()
    with pytest.raises(AttributeError):
        c.dt = 0.2  # type: ignore[misc]
    assert c.replace(dt=0.05).dt == 0.05
    with pytest.raises(ValueError, match="dt"):
        c.replace(dt=-1.0)


def test_layout_sizes():
    c = ODGConfig(n_defenders=4, n_attackers=3)
    assert c.n_agents == 7
    assert c.obs_dim == 4 + 2 * 6
    assert c.replace(alive_flags=True).obs_dim == 4 + 3 * 6
    assert c.state_dim == 5 * 7 + 2
    assert c.agent_names == [f"defender_{i}" for i in range(4)] + [f"attacker_{i}" for i in range(3)]


def test_to_dict_round_trips():
    c = ODGConfig(n_defenders=2, agent_radius=(0.06, 0.04), crash_mode="continue")
    assert ODGConfig.from_kwargs(**c.to_dict()) == c


def test_make_config_is_the_one_merge_of_a_base_and_overrides():
    base = ODGConfig(n_defenders=4, crash_mode="continue")
    assert make_config() == ODGConfig()
    assert make_config(preset="3v5") == ODGConfig(n_defenders=3, n_attackers=5)
    assert make_config(base) is base  # nothing to override: the base itself
    merged = make_config(base, max_cycles=40)
    assert (merged.n_defenders, merged.crash_mode, merged.max_cycles) == (4, "continue", 40)
    with pytest.raises(TypeError, match="max_cyclez"):
        make_config(base, max_cyclez=40)
    with pytest.raises(TypeError, match="dict"):
        make_config({"n_defenders": 4})  # type: ignore[arg-type]


def test_every_shell_merges_config_and_keywords_alike():
    """The PettingZoo env, both Gymnasium envs and the evaluation all build the same config."""
    base = ODGConfig(n_attackers=4)
    want = make_config(base, crash_mode="continue", max_cycles=7)
    assert odg_env.parallel_env(config=base, crash_mode="continue", max_cycles=7).config == want
    assert odg_env.ODGTeamEnv(config=base, crash_mode="continue", max_cycles=7).config == want
    assert odg_env.ODGTeamVectorEnv(2, config=base, crash_mode="continue", max_cycles=7).config == want
    res = evaluate("zero", "zero", base, episodes=2, num_worlds=2, crash_mode="continue", max_cycles=7)
    assert res.config == want.to_dict()
