"""Round 6's traffic check (README *Training*): each training seed's best validation policy as
``ddpg+shield`` in light traffic, against the shipped policy's rows of the reference suite on
the same scenarios and seeds, and SUMO's driver's distance there.

    for s in 0 1 2 3 4; do python -m drl_safety.batch scenarios/highway_light.toml \\
        scenarios/circuit_traffic.toml scenarios/slow_leader.toml --controllers ddpg+shield \\
        --seeds 10 --workers 2 --policy runs/r6p/seed-$s/best_policy --out runs/r6eval/p-$s.csv
    done
    python results/training/traffic_eval.py results/reference.csv runs/r6eval/*.csv

Each CSV after the first is one policy's batch, named ``<variant>-<seed>.csv``; the reference
CSV gives the shipped policy's ``ddpg+shield`` rows and SUMO's driver's (``sumo``) on the same
scenario and seed. Per policy and scenario: episodes, collisions (at fault), off-road, mean
speed, distance as a share of SUMO's driver's, and the intervention rate (share of steps at
which the shield changed the command)."""

import sys
from pathlib import Path

import pandas as pd

if len(sys.argv) < 3:
    sys.exit(__doc__)
reference = pd.read_csv(sys.argv[1])
runs = {"shipped (round 3 j seed 2)": None}
for name in sys.argv[2:]:
    runs[Path(name).stem] = pd.read_csv(name)
first = next(d for d in runs.values() if d is not None)
keys = first[["scenario", "seed"]].drop_duplicates()
sumo = reference[reference.controller == "sumo"].merge(keys)[["scenario", "seed", "distance_m"]]
runs["shipped (round 3 j seed 2)"] = reference[reference.controller == "ddpg+shield"].merge(keys)

rows = []
for name, d in runs.items():
    if d is None or d.empty:
        sys.exit(f"{name}: no rows")
    d = d.merge(sumo, on=["scenario", "seed"], suffixes=("", "_sumo"))
    for scenario, g in [*d.groupby("scenario"), ("all", d)]:
        at_fault = int(g.ego_at_fault.fillna(0).sum())
        rows.append(
            {
                "policy": name,
                "scenario": scenario,
                "episodes": len(g),
                "collisions (at fault)": f"{int(g.collision.sum())} ({at_fault})",
                "off_road": int(g.off_road.sum()),
                "speed m/s": round(float(g.mean_speed_mps.mean()), 1),
                "distance share": round(float(g.distance_m.sum() / g.distance_m_sumo.sum()), 3),
                "intervention": round(float(g.shield_active_frac.mean()), 2),
            }
        )
table = pd.DataFrame(rows)
print(table[table.scenario == "all"].drop(columns="scenario").to_markdown(index=False))
print()
wide = table[table.scenario != "all"].pivot(index="policy", columns="scenario")
print(wide[["distance share", "intervention"]].to_markdown())
