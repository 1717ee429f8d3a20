"""The round-3 table of README *Training*: per run and seed, how many of the 35 one-lap test
episodes (test_circuit, highway, generated 20000-20009, every start lane) meet each item of
issue 10's goal. ``python results/training/round3/items.py`` (from the repository root)."""

from pathlib import Path

import pandas as pd

HERE = Path(__file__).parent
rows = []
for run in ("f", "g", "h", "i", "j"):
    for f in sorted((HERE / run).glob("test_goal_seed*.csv")):
        d = pd.read_csv(f)
        d = d[d.policy.str.contains("best_policy")]
        c = d[d.completed == 1]
        band = (c.speed_ratio >= 0.85) & (c.speed_ratio <= 1.0)
        over, off, lat = c.over_105_frac <= 0.01, c.mean_offset_m <= 0.3, c.peak_lat_share <= 0.9
        rows.append(
            {
                "run": f"{run} seed {f.stem[-1]}",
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
