"""The shield's ``lagged_lateral_model`` option against the kinematic lateral prediction, on the
same episodes (README, *The safety layer*, results/ablations/lagged_lateral_model.csv).

    python results/ablations/lagged_lateral_model.py SCENARIOS SEEDS CONTROLLERS OUT.csv

SCENARIOS: comma-separated scenario files; SEEDS: episodes 0..SEEDS-1 of each; CONTROLLERS:
comma-separated shielded controllers. The environment variable POLICY names a policy folder
(default: the shipped one). Two worker processes; prints the means per controller, scenario and
model."""

from __future__ import annotations

import dataclasses
import os
import sys
from multiprocessing import Pool
from typing import Any

import pandas as pd

from drl_safety.experiments.runner import make_controller_for, make_env_for, run_episode
from drl_safety.experiments.scenario import load_scenario

COLUMNS = ("distance_m", "mean_speed_mps", "shield_active_frac", "collision", "off_road")


def one(job: tuple[str, int, bool, str]) -> dict[str, Any]:
    """One episode of ``controller`` on ``path`` seed ``seed`` with the lagged model on/off."""
    path, seed, lagged, controller = job
    sc = load_scenario(path).for_seed(seed)
    shield = dataclasses.replace(sc.controller.shield, lagged_lateral_model=lagged)
    sc = dataclasses.replace(sc, controller=dataclasses.replace(sc.controller, shield=shield))
    ctrl = make_controller_for(sc, controller, os.environ.get("POLICY"))
    env = make_env_for(sc, ctrl)
    try:
        record, _ = run_episode(env, ctrl, seed=seed)
    finally:
        env.close()
    row = {"scenario": sc.name, "seed": seed, "lagged": lagged, "ctrl": controller}
    row.update({k: record[k] for k in (*COLUMNS, "max_lat_accel_mps2")})
    return row


def main(argv: list[str]) -> None:
    scenarios, seeds, controllers, out = (
        argv[0].split(","),
        int(argv[1]),
        argv[2].split(","),
        argv[3],
    )
    jobs = [
        (p, s, lagged, c)
        for p in scenarios
        for s in range(seeds)
        for lagged in (False, True)
        for c in controllers
    ]
    with Pool(2) as pool:
        rows = pool.map(one, jobs)
    table = pd.DataFrame(rows)
    table.to_csv(out, index=False)
    means = table.groupby(["ctrl", "scenario", "lagged"])[
        ["distance_m", "shield_active_frac", "collision", "off_road", "max_lat_accel_mps2"]
    ].mean()
    print(means.round(3).to_string())


if __name__ == "__main__":
    main(sys.argv[1:])
