"""Where the shielded controllers stand still in the town, and why (README *Reference results*,
"The town's waits"): every standstill over 10 s that is not a wait at a red or amber light, per
controller, from the batch's per-step traces of ``town_traffic``.

    python -m drl_safety.batch scenarios/town_traffic.toml \\
        --controllers sumo,sumo-ego-accel,ddpg+shield,blend+shield --seeds 20 --workers 2 \\
        --out runs/town/town.csv --traces runs/town/traces
    python results/town_stops.py runs/town/traces > results/town_stops.md

``standstill_s`` of the batch CSV counts only standing with the lane ahead free (freezing); a
car standing inside a junction behind a vehicle near its path is not free, so the waits found
here do not show there. A stop is a run of steps at under 0.1 m/s (the batch's standing speed)
outside a signal's hold (red or amber within 30 m, as ``standstill_s``); for each stop over
10 s the table gives where (the ego's centre, heading and reference edge: in a junction turn
that is the edge before it, whose lane rule 3b steers from) and which shield rules held the command
(share of the stop's steps with each flag set; SUMO's drivers have no flags).
"""

import math
import sys
from pathlib import Path

import pandas as pd

from drl_safety.controllers.shield import FLAG_NAMES
from drl_safety.experiments.metrics import SIGNAL_HOLD_M, STANDSTILL_MPS

LONG_S = 10.0

if len(sys.argv) != 2:
    sys.exit(__doc__)
folder = Path(sys.argv[1])
files = sorted(folder.glob("town_traffic__*__*.csv"))
if not files:
    sys.exit(f"{folder}: no town_traffic__<controller>__<seed>.csv traces")

stops = []
episodes: dict[str, int] = {}
for f in files:
    _, controller, seed = f.stem.split("__")
    episodes[controller] = episodes.get(controller, 0) + 1
    d = pd.read_csv(f)
    dt = float(d.t_s.diff().median())
    held = d.signal_state.isin(["red", "amber"]) & (d.signal_distance_m <= SIGNAL_HOLD_M)
    standing = (d.speed_mps < STANDSTILL_MPS) & ~held
    run_id = (standing != standing.shift()).cumsum()
    for _, run in d[standing].groupby(run_id[standing]):
        duration = len(run) * dt
        if duration <= LONG_S:
            continue
        row = {
            "controller": controller,
            "seed": int(seed),
            "from_s": round(float(run.t_s.iloc[0]), 1),
            "standing_s": round(duration, 1),
            "x_m": round(float(run.x_m.iloc[0]), 1),
            "y_m": round(float(run.y_m.iloc[0]), 1),
            "heading_deg": round(math.degrees(float(run.heading_rad.iloc[0])), 1),
            "edge": str(run.edge_id.iloc[0]),
        }
        flags = [f"flags_{i}" for i in range(len(FLAG_NAMES))]
        if all(c in run for c in flags):
            shares = {FLAG_NAMES[i]: run[f"flags_{i}"].mean() for i in range(1, len(FLAG_NAMES))}
            held_by = [f"{k} {v:.0%}" for k, v in sorted(shares.items(), key=lambda kv: -kv[1])]
            row["rules"] = ", ".join(h for h in held_by if not h.endswith(" 0%"))
        else:
            row["rules"] = ""
        stops.append(row)

table = pd.DataFrame(stops)
print("# Standing over 10 s in `town_traffic`, outside red and amber lights\n")
print(f"From {folder} ({len(files)} traces); `python results/town_stops.py {folder}`.\n")
summary = []
for controller, n in sorted(episodes.items()):
    mine = table[table.controller == controller] if len(table) else table
    summary.append(
        {
            "controller": controller,
            "episodes": n,
            "with a stop > 10 s": int(mine.seed.nunique()) if len(mine) else 0,
            "stops": len(mine),
            "longest s": float(mine.standing_s.max()) if len(mine) else 0.0,
            "standing s (total)": round(float(mine.standing_s.sum()), 1) if len(mine) else 0.0,
        }
    )
print(pd.DataFrame(summary).to_markdown(index=False))
print()
if len(table):
    print(table.sort_values(["controller", "seed", "from_s"]).to_markdown(index=False))
