"""What a kickdown is worth (README *The ego vehicle*, "Kickdown"): five scenarios where the ego
has to accelerate again behind leaders, run with the default car and with the same car plus a
kickdown (``[vehicle] kickdown_rpm = 6000``), for ``ddpg+shield`` and for SUMO's driver in our
car's acceleration (``sumo-ego-accel``), against SUMO's own driver; 20 seeds each.

    python results/kickdown.py results/kickdown > results/kickdown/kickdown.md

Writes the kickdown copies of the scenarios (``<name>_kick``, the same file plus the
``[vehicle]`` table) into the folder, runs the batches there (``base.csv``: the scenarios as
shipped, with ``sumo``; ``kick.csv``: the copies; ``stress_kick.csv``: three stress scenarios
with the kickdown, drawn as the originals, against ``results/stress.csv``) unless their CSVs
are complete (a batch resumes), and prints per scenario the distance as a share of SUMO's
driver's, collisions (at fault) and off-road, and the intervention rate of ``ddpg+shield``.
"""

import subprocess
import sys
from pathlib import Path

import pandas as pd

SCENARIOS = ("braking_leader", "slow_leader", "highway_light", "stop_and_go", "on_ramp_merge")
#: Stress scenarios (scenarios/stress/<name>.toml, 50 seeds) rerun with the kickdown; their
#: default-car rows are results/stress.csv's.
STRESS = ("braking_leader", "stop_and_go", "slow_in_curve")
KICKDOWN = "\n[vehicle]\nkickdown_rpm = 6000.0\n"
ROOT = Path(__file__).resolve().parent.parent

if len(sys.argv) != 2:
    sys.exit(__doc__)
out = Path(sys.argv[1])
copies = out / "scenarios"
copies.mkdir(parents=True, exist_ok=True)
for name in SCENARIOS:
    text = (ROOT / "scenarios" / f"{name}.toml").read_text()
    if "[vehicle]" in text:
        sys.exit(f"scenarios/{name}.toml has its own [vehicle] table")
    head = f'name = "{name}"'
    if head not in text:
        sys.exit(f"scenarios/{name}.toml: no line {head}")
    (copies / f"{name}_kick.toml").write_text(
        text.replace(head, f'name = "{name}_kick"') + KICKDOWN
    )
for name in STRESS:  # the same ranges, seed by seed (ranges_as the original)
    text = (ROOT / "scenarios" / "stress" / f"{name}.toml").read_text()
    head = f'name = "stress_{name}"'
    if head not in text or "[vehicle]" in text or "ranges_as" in text:
        sys.exit(f"scenarios/stress/{name}.toml: expected {head}, no [vehicle], no ranges_as")
    paired = f'name = "stress_{name}_kick"\nranges_as = "stress_{name}"'
    (copies / f"stress_{name}_kick.toml").write_text(text.replace(head, paired) + KICKDOWN)


def batch(files: list[Path], controllers: str, csv: Path, seeds: int = 20) -> None:
    cmd = [sys.executable, "-m", "drl_safety.batch", *map(str, files), "--controllers"]
    cmd += [controllers, "--seeds", str(seeds), "--workers", "2", "--out", str(csv)]
    subprocess.run([*cmd, "--no-progress"], check=True, stdout=sys.stderr)


shipped = [ROOT / "scenarios" / f"{n}.toml" for n in SCENARIOS]
batch(shipped, "ddpg+shield,sumo-ego-accel,sumo", out / "base.csv")
batch(
    [copies / f"{n}_kick.toml" for n in SCENARIOS], "ddpg+shield,sumo-ego-accel", out / "kick.csv"
)
stress_files = [copies / f"stress_{n}_kick.toml" for n in STRESS]
batch(stress_files, "ddpg+shield", out / "stress_kick.csv", seeds=50)

base = pd.read_csv(out / "base.csv")
kick = pd.read_csv(out / "kick.csv").assign(scenario=lambda d: d.scenario.str.removesuffix("_kick"))
sumo = base[base.controller == "sumo"].groupby("scenario").distance_m.sum()
rows = []
for car, d in (("default", base), ("kickdown", kick)):
    for (scenario, controller), g in d[d.controller != "sumo"].groupby(["scenario", "controller"]):
        rows.append(
            {
                "scenario": scenario,
                "controller": controller,
                "car": car,
                "distance share": round(float(g.distance_m.sum() / sumo[scenario]), 3),
                "collisions (at fault)": f"{int(g.collision.sum())} "
                f"({int(g.ego_at_fault.fillna(0).sum())})",
                "off-road": int(g.off_road.sum()),
                "intervention": round(float(g.shield_active_frac.mean()), 2)
                if controller.endswith("+shield")
                else None,
            }
        )
    pooled = d[d.controller != "sumo"].groupby("controller").distance_m.sum() / sumo.sum()
    for controller, share in pooled.items():
        rows.append(
            {
                "scenario": "all five",
                "controller": controller,
                "car": car,
                "distance share": round(share, 3),
            }
        )
table = pd.DataFrame(rows).sort_values(["controller", "scenario", "car"], kind="stable")
print("# Kickdown: distance as a share of SUMO's driver's, 20 seeds per row\n")
print(f"`python results/kickdown.py {out}`\n")
print(table.astype(object).where(table.notna(), "").to_markdown(index=False))

stress = pd.read_csv(ROOT / "results" / "stress.csv")
stress_kick = pd.read_csv(out / "stress_kick.csv")
rows = []
for name in STRESS:
    scenario = f"stress_{name}"
    sumo_m = stress[(stress.scenario == scenario) & (stress.controller == "sumo")].distance_m.sum()
    default = stress[(stress.scenario == scenario) & (stress.controller == "ddpg+shield")]
    kicked = stress_kick[stress_kick.scenario == f"{scenario}_kick"]
    for car, g in (("default (results/stress.csv)", default), ("kickdown", kicked)):
        rows.append(
            {
                "scenario": scenario,
                "car": car,
                "episodes": len(g),
                "distance share": round(float(g.distance_m.sum() / sumo_m), 3),
                "collisions (at fault)": f"{int(g.collision.sum())} "
                f"({int(g.ego_at_fault.fillna(0).sum())})",
                "off-road": int(g.off_road.sum()),
                "intervention": round(float(g.shield_active_frac.mean()), 2),
            }
        )
print("\n## Stress scenarios, `ddpg+shield`, 50 seeds (the same draws)\n")
print(pd.DataFrame(rows).to_markdown(index=False))
