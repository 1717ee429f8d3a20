"""The whole suite with another ego car (README *Reference results*, "A real car's steering and
gearbox"): every scenario of ``scenarios/`` (20 seeds) and ``scenarios/stress/`` (50) copied
with extra TOML tables, ``ddpg+shield`` run on the copies, and compared with its committed
rows of ``results/reference.csv`` / ``results/stress.csv`` (the default car) against SUMO's
driver's there.

    python results/car_variant.py results/car_variant > results/car_variant/car_variant.md

The variant (``EXTRA``): a real car's 35 degrees of steering lock, a kickdown at 6000 rpm
(*The ego vehicle*), and rule 11's sweep margin 0.1 m instead of 0.3. The copies are named
``<name>_variant`` and draw their ranges as the originals (``ranges_as``), so every episode
meets the same situation as its committed twin. The batch resumes; its CSV is ``variant.csv``
in the folder.
"""

import subprocess
import sys
from pathlib import Path

import pandas as pd

EXTRA = """
[vehicle]
max_wheel_angle = 0.610865
kickdown_rpm = 6000.0

[controller.shield]
sweep_margin_m = 0.1
"""
ROOT = Path(__file__).resolve().parent.parent
SUITES = (("reference", ROOT / "scenarios", 20), ("stress", ROOT / "scenarios" / "stress", 50))

if len(sys.argv) != 2:
    sys.exit(__doc__)
out = Path(sys.argv[1])
rows = []
pooled_lines = []
for suite, folder, seeds in SUITES:
    copies = out / suite
    copies.mkdir(parents=True, exist_ok=True)
    for path in sorted(folder.glob("*.toml")):
        text = path.read_text()
        name = next(
            line.split("=", 1)[1].strip().strip('"')
            for line in text.splitlines()
            if line.startswith("name = ")
        )
        if "[vehicle]" in text or "[controller" in text:
            sys.exit(f"{path}: has its own [vehicle] or [controller] table")
        head = f'name = "{name}"'
        renamed = f'name = "{name}_variant"'
        if "ranges_as" not in text:
            renamed += f'\nranges_as = "{name}"'
        (copies / path.name).write_text(text.replace(head, renamed, 1) + EXTRA)
    csv = out / f"{suite}_variant.csv"
    cmd = [sys.executable, "-m", "drl_safety.batch", str(copies), "--controllers", "ddpg+shield"]
    cmd += ["--seeds", str(seeds), "--workers", "2", "--out", str(csv), "--no-progress"]
    subprocess.run(cmd, check=True, stdout=sys.stderr)
    committed = pd.read_csv(ROOT / "results" / f"{suite}.csv")
    variant = pd.read_csv(csv).assign(scenario=lambda d: d.scenario.str.removesuffix("_variant"))
    sumo = committed[committed.controller == "sumo"].groupby("scenario").distance_m.sum()
    default = committed[committed.controller == "ddpg+shield"]
    for scenario in sorted(variant.scenario.unique()):
        row = {"suite": suite, "scenario": scenario}
        for car, d in (("default", default), ("variant", variant)):
            g = d[d.scenario == scenario]
            row[f"share {car}"] = round(float(g.distance_m.sum() / sumo[scenario]), 3)
            row[f"collisions (at fault) {car}"] = (
                f"{int(g.collision.sum())} ({int(g.ego_at_fault.fillna(0).sum())})"
            )
            row[f"off-road {car}"] = int(g.off_road.sum())
            row[f"intervention {car}"] = round(float(g.shield_active_frac.mean()), 2)
        rows.append(row)
    for car, d in (("default", default), ("variant", variant)):
        pooled = d[d.scenario.isin(variant.scenario.unique())]
        pooled_lines.append(
            f"- {suite}, {car} car: {len(pooled)} episodes, distance share "
            f"{pooled.distance_m.sum() / sumo.sum():.3f}, collisions {int(pooled.collision.sum())}"
            f" ({int(pooled.ego_at_fault.fillna(0).sum())} at fault), off-road "
            f"{int(pooled.off_road.sum())}, intervention {pooled.shield_active_frac.mean():.2f}"
        )
table = pd.DataFrame(rows)
print("# `ddpg+shield` with 35 degrees of lock, a kickdown and rule 11's margin 0.1 m\n")
print(f"Against the default car's committed rows; `python results/car_variant.py {out}`.\n")
print("\n".join(pooled_lines) + "\n")
print(table.to_markdown(index=False))
