"""The shipped configuration: config/paper.yaml loads, and config/params.yaml (ROS 2 parameters of both
nodes) holds exactly the same scalar values (CONTRACT section 1)."""
from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
import yaml

from uav_isac_ros import paths
from uav_isac_ros.scenario import LIST_KEYS, Scenario, load_scenario, model_of

CONFIG = Path(__file__).resolve().parent.parent / "config"


def _scalars(d):
    return {k: v for k, v in d.items() if not isinstance(v, (list, dict))}


def test_paper_yaml_loads_with_the_paper_parameters():
    sc = load_scenario(CONFIG / "paper.yaml")
    # Section V: T = 100 s, N = 25, V = 10 m/s, H = 20 m, L = 5, xi_l = 10 m^2, d0_bar = 250 m, K = 5, r = 50 m
    assert (sc.period_s, sc.num_slots, sc.max_speed_mps, sc.altitude_m, sc.localization_slots) == (100.0, 25, 10.0, 20.0, 5)
    assert (sc.crb_max_m2, sc.detection_radius_m, sc.num_users) == (10.0, 250.0, 5)
    assert (sc.transmit_power_dbm, sc.channel_gain_db, sc.comm_noise_dbm, sc.sensing_noise_dbm) == (20.0, -60.0, -100.0, -100.0)
    assert (sc.rcs_gain_db, sc.range_noise_scale) == (53.0, 100.0)
    (disc,) = sc.region.parts
    assert disc.center_m == (0.0, 0.0) and disc.radius_m == 50.0
    # users inside the 400 m x 400 m area
    assert np.all(np.abs(sc.users_m) <= 200.0)
    m = model_of(sc)
    assert m.slot_s == pytest.approx(4.0) and m.max_step_m == pytest.approx(40.0)


def test_params_yaml_has_exactly_the_scalar_values_of_paper_yaml():
    paper = yaml.safe_load((CONFIG / "paper.yaml").read_text())
    params = yaml.safe_load((CONFIG / "params.yaml").read_text())
    assert set(params) == {"/**"}
    ros = params["/**"]["ros__parameters"]
    assert set(params["/**"]) == {"ros__parameters"}
    p_scalars, r_scalars = _scalars(paper), _scalars(ros)
    # every scalar of params.yaml is in paper.yaml with the same value and type, and vice versa
    assert set(r_scalars) == set(p_scalars)
    for k in r_scalars:
        assert r_scalars[k] == p_scalars[k], k
        assert type(r_scalars[k]) is type(p_scalars[k]), k
    assert not set(LIST_KEYS) & set(ros)  # users and regions are topics, not parameters
    # and the parameters alone plus the paper's users and regions make the same scenario
    sc = Scenario.from_dict({**ros, **{k: paper[k] for k in LIST_KEYS}})
    assert sc.to_dict() == Scenario.from_dict(paper).to_dict()


def test_config_paths_find_the_shipped_files():
    assert paths.config_dir().is_dir()
    assert paths.default_scenario_path().name == "paper.yaml" and paths.default_scenario_path().is_file()
    assert paths.default_params_path().name == "params.yaml" and paths.default_params_path().is_file()
    assert load_scenario(paths.default_scenario_path()).to_dict() == load_scenario(CONFIG / "paper.yaml").to_dict()
