"""Which of the safety layer's rules make its intervention rate, per scenario: from the traces
of a batch (``--traces DIR``), the share of the steps in which each rule's flag is set
(several may be set in one step), beside ``intervened`` (the batch's ``shield_active_frac``).

    python -m drl_safety.batch DIR --controllers ddpg+shield --seeds 20 --out ROWS.csv \\
        --traces TRACES
    python results/intervention_by_rule.py TRACES > OUT.md

A trace file is ``<scenario>__<controller>__<seed>.csv`` with columns ``flags_<i>`` in the
order of :data:`drl_safety.controllers.shield.FLAG_NAMES`.
"""

import sys
from pathlib import Path

import pandas as pd

from drl_safety.controllers.shield import FLAG_NAMES

if len(sys.argv) != 2:
    sys.exit(__doc__)
files = sorted(Path(sys.argv[1]).glob("*__*__*.csv"))
if not files:
    sys.exit(f"{sys.argv[1]}: no trace files (<scenario>__<controller>__<seed>.csv)")
rows = []
for path in files:
    scenario, controller, seed = path.stem.split("__")
    trace = pd.read_csv(path)
    missing = [f"flags_{i}" for i in range(len(FLAG_NAMES)) if f"flags_{i}" not in trace]
    if missing:
        sys.exit(f"{path}: no {', '.join(missing)} (not a shielded controller's trace?)")
    shares = {name: float((trace[f"flags_{i}"] > 0).mean()) for i, name in enumerate(FLAG_NAMES)}
    rows.append({"scenario": scenario, "controller": controller, "seed": int(seed), **shares})
frame = pd.DataFrame(rows)
table = frame.groupby(["scenario", "controller"])[list(FLAG_NAMES)].mean()
table.insert(0, "episodes", frame.groupby(["scenario", "controller"]).size())
# Rules that never act in these episodes are left out of the table.
acting = [name for name in FLAG_NAMES if table[name].max() > 0.0]
print(f"Share of the steps with each rule's flag set, mean over {len(files)} episodes' traces.")
print()
print(table[["episodes", *acting]].round(3).to_markdown())
