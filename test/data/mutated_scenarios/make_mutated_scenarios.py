"""Writes the mutated scenario files of this folder and ``expected.json`` (what ``uav-isac-plan`` must answer).

    .venv/bin/python test/data/mutated_scenarios/make_mutated_scenarios.py

Each file is the small test scenario (N = 10, L = 3, three users around a 20 m disc; as ``test/conftest.py``)
with one mutation: a key dropped, duplicated or retyped, an extreme or non-finite number, a huge or empty list,
nested garbage, broken YAML; or a valid variant that plans (exit 0) or is infeasible (exit 3). ``expected.json``
maps each file to the exit codes allowed and a text the message must contain (the key for exit 2, the
constraint for exit 3). ``test/cli/test_plan_cli_fuzz.py`` runs every file through the CLI. Deterministic:
rerunning rewrites the same files.
"""
from __future__ import annotations

import copy
import json
import math
from pathlib import Path

import yaml

HERE = Path(__file__).resolve().parent
BASE = {
    "altitude_m": 20.0, "period_s": 40.0, "num_slots": 10, "max_speed_mps": 10.0, "localization_slots": 3,
    "transmit_power_dbm": 20.0, "channel_gain_db": -60.0, "comm_noise_dbm": -100.0, "sensing_noise_dbm": -100.0,
    "rcs_gain_db": 53.0, "range_noise_scale": 100.0, "crb_max_m2": 0.05, "detection_radius_m": 120.0,
    "frame_id": "map", "random_seed": 0,
    "users": [[-100.0, 60.0], [90.0, 70.0], [10.0, -110.0]],
    "sensing_regions": [{"circle": {"center": [0.0, 0.0], "radius": 20.0}}],
    "max_iterations": 4, "time_limit_s": 1.0,
}
PLANNED = [0]  # a valid variant: planned (exit 0; the CLI test checks the certificate)
PLANNED_OR_LIMIT = [0, 4]  # a valid variant under a tight time limit: planned, or the limit came first


def _with(**changes) -> dict:
    d = copy.deepcopy(BASE)
    d.update(changes)
    return d


def _without(key: str) -> dict:
    d = copy.deepcopy(BASE)
    del d[key]
    return d


def cases() -> list[tuple[str, object, list[int], str]]:
    """(file stem, scenario mapping, raw YAML text or raw bytes, allowed exit codes, text the message must contain)."""
    out: list[tuple[str, object, list[int], str]] = []
    for key in ("altitude_m", "num_slots", "users", "sensing_regions", "crb_max_m2", "frame_id"):
        out.append((f"drop_{key}", _without(key), [2], key))
    for key, value in [("altitude_m", "high"), ("num_slots", [10]), ("max_speed_mps", {"v": 10}), ("period_s", True),
                       ("users", "everywhere"), ("sensing_regions", {"circle": 3}), ("frame_id", 12),
                       ("random_seed", -3), ("method", "fastest"), ("localization_slots", 2.5)]:
        out.append((f"retype_{key}", _with(**{key: value}), [2], key))
    for key, value in [("transmit_power_dbm", 1e6), ("channel_gain_db", -1e4), ("comm_noise_dbm", 1e300),
                       ("rcs_gain_db", 400.0), ("altitude_m", 1e5), ("altitude_m", 1e-9), ("period_s", 1e12),
                       ("max_speed_mps", 1e9), ("range_noise_scale", 1e30), ("crb_max_m2", 1e300),
                       ("detection_radius_m", 1e9), ("num_slots", 10_000_000), ("num_slots", 10**30),
                       ("time_limit_s", 1e300), ("max_iterations", 10**12), ("random_seed", 2**70)]:
        out.append((f"extreme_{key}_{value:g}".replace("+", ""), _with(**{key: value}), [2], key))
    for key, value in [("altitude_m", math.nan), ("crb_max_m2", math.inf), ("transmit_power_dbm", -math.inf),
                       ("detection_radius_m", math.nan)]:
        out.append((f"nonfinite_{key}_{value}", _with(**{key: value}), [2], key))
    out += [
        ("users_empty", _with(users=[]), [2], "users"),
        ("users_huge", _with(users=[[float(i % 200) - 100.0, float(i // 200)] for i in range(5000)]), [2], "users"),
        ("users_far", _with(users=[[2e7, 0.0]]), [2], "users[0]"),
        ("regions_empty", _with(sensing_regions=[]), [2], "sensing_regions"),
        ("regions_many", _with(sensing_regions=[{"circle": {"center": [float(i), 0.0], "radius": 1.0}} for i in range(101)]), [2],
         "sensing_regions"),
        ("polygon_huge", _with(sensing_regions=[{"polygon": [[round(20.0 * math.cos(2 * math.pi * i / 10001), 2),
                                                               round(20.0 * math.sin(2 * math.pi * i / 10001), 2)]
                                                              for i in range(10001)]}]), [2], "sensing_regions[0].polygon"),
        ("polygon_nested_garbage", _with(sensing_regions=[{"polygon": [[0.0, [1.0]], {"x": 1}, None]}]), [2],
         "sensing_regions[0].polygon[0]"),
        ("circle_radius_huge", _with(sensing_regions=[{"circle": {"center": [0.0, 0.0], "radius": 1e9}}]), [2],
         "sensing_regions[0].circle.radius"),
        ("circle_extra_key", _with(sensing_regions=[{"circle": {"center": [0.0, 0.0], "radius": 20.0, "z": 1}}]), [2],
         "sensing_regions[0].circle"),
        ("nested_garbage_root", {"scenario": copy.deepcopy(BASE)}, [2], "scenario"),
        ("slots_times_window", _with(num_slots=2000, localization_slots=20, period_s=8000.0), [2], "localization_slots"),
        ("slots_times_users", _with(num_slots=2000, period_s=8000.0,
                                    users=[[float(i), 150.0] for i in range(-60, 60)]), [2], "users"),
        ("both_detection_keys", _with(detection_snr_db=10.0), [2], "detection_snr_db"),
        ("unknown_key", _with(altitude=20.0), [2], "altitude"),
        # broken YAML and roots that are not a mapping
        ("yaml_unclosed", "altitude_m: [1, 2\n", [2], "not valid YAML"),
        ("yaml_tab_indent", "users:\n\t- [1, 2]\n", [2], "not valid YAML"),
        ("yaml_list_root", "- 1\n- 2\n", [2], "<root>"),
        ("yaml_scalar_root", "42\n", [2], "<root>"),
        ("yaml_empty", "", [2], "missing"),
        ("yaml_number_keys", "1: 2\nnull: 3\n", [2], "unknown key"),
        ("yaml_unhashable_key", "? [1, 2]\n: 3\n", [2], "not valid YAML"),
        ("binary_garbage", b"\xff\xfe\x00garbage\x80\x81", [2], "not UTF-8"),
        ("yaml_duplicate_key_bad_last", yaml.safe_dump(BASE, sort_keys=False) + "num_slots: -4\n", [2], "num_slots"),
        # valid variants: infeasible with a reason, or planned
        ("infeasible_speed_1e-6", _with(max_speed_mps=1e-6), [3], "max_speed_mps"),
        ("infeasible_speed_1e-3", _with(max_speed_mps=1e-3), [3], "max_speed_mps"),
        ("infeasible_empty_omega", _with(detection_radius_m=15.0), [3], "deployment region"),
        ("infeasible_speed_scp", _with(max_speed_mps=1e-6, method="scp"), [3], "max_speed_mps"),
        ("planned_base", _with(), PLANNED, "min throughput"),
        ("planned_duplicate_key_good_last", yaml.safe_dump(_with(altitude_m=1e9), sort_keys=False) + "altitude_m: 25.0\n",
         PLANNED, "min throughput"),
        ("planned_power_at_range_edge", _with(transmit_power_dbm=40.0, crb_max_m2=0.5), PLANNED, "min throughput"),
        ("planned_polygon", _with(sensing_regions=[{"polygon": [[-15.0, -10.0], [15.0, -10.0], [0.0, 15.0]]}],
                                  crb_max_m2=0.5), PLANNED, "min throughput"),
        ("planned_snr_threshold", _with(detection_snr_db=20.0, detection_radius_m=None), PLANNED, "min throughput"),
        ("planned_one_user", _with(users=[[50.0, 50.0]]), PLANNED, "min throughput"),
        ("planned_tiny_time_limit", _with(time_limit_s=1e-3), PLANNED_OR_LIMIT, ""),
        ("planned_scp", _with(method="scp", max_iterations=3), PLANNED, "min throughput"),
    ]
    return out


def main() -> None:
    for old in HERE.glob("*.yaml"):
        old.unlink()
    expected = {}
    for stem, data, codes, text in cases():
        name = f"{stem}.yaml"
        if isinstance(data, bytes):
            (HERE / name).write_bytes(data)
            expected[name] = {"exit_codes": codes, "message_contains": text}
            continue
        if isinstance(data, str):
            body = data
        else:
            data = {k: v for k, v in data.items() if v is not None} if isinstance(data, dict) else data
            body = yaml.safe_dump(data, sort_keys=False, default_flow_style=None, width=120)
        (HERE / name).write_text(f"# mutated scenario (make_mutated_scenarios.py): {stem}\n" + body)
        expected[name] = {"exit_codes": codes, "message_contains": text}
    (HERE / "expected.json").write_text(json.dumps(expected, indent=1, sort_keys=True) + "\n")
    print(f"wrote {len(expected)} scenarios to {HERE}")


if __name__ == "__main__":
    main()
