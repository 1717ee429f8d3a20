"""Safety on the test town: shielded controllers with and without rule 11 (the swept path of
tight turns), beside SUMO's own driver.

The town is ``tests/road_helpers.build_city`` (a 3 x 3 grid of two-way streets, a bent middle
row, guessed sidewalks and traffic lights; built by netconvert into a temporary folder);
random starts, 15 generated vehicles per km and lane, 600 steps (60 s) per episode, seeds
0..N-1. Per controller and rule-11 setting it prints episodes, collisions, those at the ego's
fault, off-road episodes, mean distance, the total standstill time, and the wall-clock
microseconds per env step of the whole run (controller and env; a collision ends an episode
early, so the two settings do not run the same number of steps: compare per step)::

    python benchmarks/town_safety.py                       # 15 seeds, rule 11 on and off
    python benchmarks/town_safety.py --seeds 5 --controllers tracking+shield --rule11 on
"""

from __future__ import annotations

import argparse
import sys
import tempfile
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "tests"))

from road_helpers import build_city

from drl_safety.controllers import make_controller
from drl_safety.controllers.shield import ShieldConfig
from drl_safety.env.driving_env import SumoDrivingEnv
from drl_safety.experiments.runner import run_episode
from drl_safety.world.traffic import TrafficSpec
from drl_safety.world.vehicle import VehicleParams

DEFAULT_CONTROLLERS = "sumo,tracking+shield,ddpg+shield,blend+shield,adaptive+shield"


def run(city: Path, name: str, seeds: int, sweep: bool) -> dict[str, float]:
    """Totals over ``seeds`` random-start episodes of controller ``name``."""
    shielded = name.endswith("+shield")
    ctl = make_controller(
        name,
        vehicle=VehicleParams(),
        step_s=0.1,
        shield=ShieldConfig(sweep_check=sweep) if shielded else None,
    )
    env = SumoDrivingEnv(
        net_file=city,
        random_start=True,
        max_steps=600,
        traffic=TrafficSpec(density_veh_per_km_lane=15.0),
        ego_driver="sumo" if name == "sumo" else "python",
    )
    tot = dict(
        episodes=0, collisions=0, at_fault=0, off_road=0, distance_m=0.0, standstill_s=0.0, steps=0
    )
    t0 = time.perf_counter()
    try:
        for seed in range(seeds):
            rec, _ = run_episode(env, ctl, seed=seed)
            tot["episodes"] += 1
            tot["collisions"] += int(rec["collision"])
            tot["at_fault"] += int(bool(rec["ego_at_fault"]))
            tot["off_road"] += int(rec["off_road"])
            tot["distance_m"] += float(rec["distance_m"])
            tot["standstill_s"] += float(rec["standstill_s"])
            tot["steps"] += int(rec["steps"])
    finally:
        env.close()
    tot["us_per_step"] = 1e6 * (time.perf_counter() - t0) / max(1, tot["steps"])
    return tot


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    p.add_argument("--seeds", type=int, default=15)
    p.add_argument("--controllers", default=DEFAULT_CONTROLLERS)
    p.add_argument("--rule11", choices=("on", "off", "both"), default="both")
    args = p.parse_args()
    settings = {"on": (True,), "off": (False,), "both": (True, False)}[args.rule11]
    with tempfile.TemporaryDirectory() as tmp:
        city = build_city(Path(tmp))
        print(
            f"{'controller':<18} {'rule 11':>7} {'eps':>4} {'coll':>5} {'fault':>5} "
            f"{'off':>4} {'mean dist m':>11} {'stand s':>8} {'us/step':>8}"
        )
        for name in args.controllers.split(","):
            walls = {}
            for sweep in settings if name.endswith("+shield") else (True,):
                r = run(city, name, args.seeds, sweep)
                walls[sweep] = r["us_per_step"]
                label = ("on" if sweep else "off") if name.endswith("+shield") else "-"
                print(
                    f"{name:<18} {label:>7} {r['episodes']:>4} {r['collisions']:>5} "
                    f"{r['at_fault']:>5} {r['off_road']:>4} "
                    f"{r['distance_m'] / max(1, r['episodes']):>11.1f} "
                    f"{r['standstill_s']:>8.1f} {r['us_per_step']:>8.0f}",
                    flush=True,
                )
            if len(walls) == 2:
                print(
                    f"{'':<18} time per step on/off: {walls[True] / walls[False]:.3f}", flush=True
                )


if __name__ == "__main__":
    main()
