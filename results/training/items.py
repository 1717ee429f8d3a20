"""Issue 10's goal items per training run and seed (README *Training*, the round 3 and 4
tables): how many of the 35 one-lap test episodes (test_circuit, highway, generated
20000-20009, every start lane) of each seed's best validation policy meet each item.

    python results/training/items.py results/training/round3/{f,g,h,i,j} results/training/round4/k

Each argument is a variant's folder holding ``test_goal_seed<N>.csv`` (the ``test_goal.csv``
that ``python -m drl_safety.train --test-seeds ...`` writes per seed); the run is named by the
folder's name."""

import sys
from pathlib import Path

import pandas as pd

if len(sys.argv) < 2:
    sys.exit(__doc__)
rows = []
for folder in map(Path, sys.argv[1:]):
    files = sorted(folder.glob("test_goal_seed*.csv"))
    if not files:
        sys.exit(f"{folder}: no test_goal_seed*.csv")
    for f in files:
        d = pd.read_csv(f)
        d = d[d.policy.str.contains("best_policy")]
        c = d[d.completed == 1]
        band = (c.speed_ratio >= 0.85) & (c.speed_ratio <= 1.0)
        over, off, lat = c.over_105_frac <= 0.01, c.mean_offset_m <= 0.3, c.peak_lat_share <= 0.9
        rows.append(
            {
                "run": f"{folder.name} seed {f.stem.removeprefix('test_goal_seed')}",
                "completed": f"{len(c)}/{len(d)}",
                "off_road": int((d.termination == "off_road").sum()),
                "in_band": int(band.sum()),
                "over_ok": int(over.sum()),
                "offset_ok": int(off.sum()),
                "lat_ok": int(lat.sum()),
                "all_items": int((band & over & off & lat).sum()),
                "peak_lat": round(float(d.peak_lat_share.max()), 3),
            }
        )
print(pd.DataFrame(rows).to_markdown(index=False))
