"""Randomised scenarios: ranges [lo, hi] drawn per seed, validated on load (experiments/ranges)."""

from __future__ import annotations

from pathlib import Path

import pytest

from drl_safety.errors import ConfigError
from drl_safety.experiments.scenario import load_scenario, load_scenarios
from drl_safety.paths import SCENARIO_DIR

BASE = """
name = "r"
net = "highway"
ego_route = ["h0", "h1", "h2", "hm", "h3", "h4"]
duration_s = 20.0
seeds = 10

[ego]
lane = 1
speed_mps = {ego_speed}
start_pos_m = 20.0

[[events]]
type = "braking_leader"
gap_m = {gap}
speed_mps = 20.0
decel_mps2 = {decel}
"""


def _write(tmp_path: Path, **values: str) -> Path:
    params = {"ego_speed": "20.0", "gap": "30.0", "decel": "6.0", **values}
    path = tmp_path / "r.toml"
    path.write_text(BASE.format(**params))
    return path


def test_a_range_is_drawn_per_seed_within_its_bounds_and_reproducibly(tmp_path: Path) -> None:
    sc = load_scenario(_write(tmp_path, gap="[8.0, 60.0]", ego_speed="[15.0, 25.0]"))
    assert [r.key for r in sc.ranges] == ["ego.speed_mps", "events[0].gap_m"]
    draws = [sc.for_seed(s) for s in sc.seeds]
    gaps = [d.events[0].params["gap_m"] for d in draws]
    speeds = [d.ego.speed_mps for d in draws]
    assert all(8.0 <= g <= 60.0 for g in gaps) and all(15.0 <= v <= 25.0 for v in speeds)
    assert len(set(gaps)) == len(gaps)  # different seeds, different draws
    again = load_scenario(_write(tmp_path, gap="[8.0, 60.0]", ego_speed="[15.0, 25.0]"))
    assert again.for_seed(3) == sc.for_seed(3)
    assert sc.for_seed(3).ranges == ()  # a drawn scenario is concrete
    # the template holds the middle of each range
    assert sc.events[0].params["gap_m"] == pytest.approx(34.0)


def test_a_scenario_without_ranges_is_its_own_draw(tmp_path: Path) -> None:
    sc = load_scenario(_write(tmp_path))
    assert sc.ranges == () and sc.for_seed(5) is sc


def test_a_range_outside_the_fields_bounds_is_an_error_naming_key_and_seed(
    tmp_path: Path,
) -> None:
    # decel_mps2 of a scripted leader is bounded (<= SUMO's emergency decel); 2..40 crosses it
    with pytest.raises(ConfigError, match=r"events\[0\]\.decel_mps2.*seed \d+ draws"):
        load_scenario(_write(tmp_path, decel="[2.0, 40.0]"))


@pytest.mark.parametrize("bad", ["[60.0, 8.0]", "[8.0, nan]"])
def test_a_malformed_range_is_an_error_naming_the_key(tmp_path: Path, bad: str) -> None:
    with pytest.raises(ConfigError, match=r"events\[0\]\.gap_m"):
        load_scenario(_write(tmp_path, gap=bad))


def test_ranges_as_draws_another_scenarios_situations(tmp_path: Path) -> None:
    """A variant with ``ranges_as`` = the original's name draws what the original draws, seed
    by seed; without it, its own name gives other draws."""
    original = load_scenario(_write(tmp_path, gap="[8.0, 60.0]", decel="[3.0, 9.0]"))
    variant_doc = BASE.format(ego_speed="20.0", gap="[8.0, 60.0]", decel="[3.0, 9.0]")
    paired = tmp_path / "paired.toml"
    paired.write_text(variant_doc.replace('name = "r"', 'name = "r2"\nranges_as = "r"'))
    unpaired = tmp_path / "unpaired.toml"
    unpaired.write_text(variant_doc.replace('name = "r"', 'name = "r2"'))
    p, u = load_scenario(paired), load_scenario(unpaired)
    for seed in range(10):
        a, b, c = (s.for_seed(seed).events[0].params for s in (original, p, u))
        assert (a["gap_m"], a["decel_mps2"]) == (b["gap_m"], b["decel_mps2"])
        assert a["gap_m"] != c["gap_m"]
        assert p.for_seed(seed).name == "r2"


def test_the_instant_stress_scenarios_are_paired_with_the_gradual_ones() -> None:
    """The shipped ``*_instant`` stress scenarios see their twin's situations, seed by seed;
    only SUMO's lane-change duration differs (one step against the default 3 s)."""
    for twin in ("cut_in_left", "cut_in_right", "ramp_merge_heavy"):
        gradual = load_scenario(SCENARIO_DIR / "stress" / f"{twin}.toml")
        instant = load_scenario(SCENARIO_DIR / "stress" / f"{twin}_instant.toml")
        assert instant.lane_change_duration_s == 0.0
        assert gradual.lane_change_duration_s == 3.0
        for seed in (0, 17, 49):
            a, b = instant.for_seed(seed), gradual.for_seed(seed)
            assert a.ego == b.ego and a.events == b.events and a.traffic == b.traffic


def test_the_stress_suite_loads_with_fifty_seeds_and_ranges() -> None:
    suite = load_scenarios([SCENARIO_DIR / "stress"])
    assert len(suite) >= 6
    for sc in suite:
        assert len(sc.seeds) == 50 and sc.ranges, sc.name
    first = {sc.name: sc.for_seed(0).ego.speed_mps for sc in suite}
    assert len(set(first.values())) > 1  # scenarios draw independently


@pytest.mark.sumo
def test_a_batch_job_runs_the_seeds_draw(tmp_path: Path) -> None:
    from drl_safety.experiments.batch import Job, run_job

    sc = load_scenario(_write(tmp_path, ego_speed="[5.0, 30.0]"))
    record = {}
    for seed in (0, 1):
        job = Job(scenario=sc, controller="tracking", controller_name="tracking", seed=seed)
        record[seed] = run_job(job)
    assert record[0]["distance_m"] != record[1]["distance_m"]
    again = run_job(Job(scenario=sc, controller="tracking", controller_name="tracking", seed=1))
    assert again["distance_m"] == record[1]["distance_m"]
