"""A candidate policy in traffic against the shipped one, side by side on the same episodes.

    python results/policy_in_traffic.py results/reference.csv CANDIDATE.csv \\
        [results/stress.csv CANDIDATE_STRESS.csv ...]

Arguments come in pairs: a committed suite (the shipped policy's rows and SUMO's driver's) and
a batch of the same scenarios and seeds run with ``--policy`` the candidate, for any of the
controllers that use a policy (``ddpg+shield``, ``blend+shield``, ...). Per suite and
controller, for the shipped policy and the candidate: collisions (at fault), off-road episodes,
mean speed, the mean distance as a share of SUMO's driver's (pooled, and the number of
scenarios under 0.95), the intervention rate and freezing episodes
(:func:`drl_safety.experiments.analysis.against_baseline`); then per scenario the distance
share and the intervention rate of both. Only the (scenario, seed) pairs present in both files
are compared."""

import sys
from pathlib import Path

import pandas as pd

from drl_safety.experiments.analysis import against_baseline, fault_flags, load_results

if len(sys.argv) < 3 or len(sys.argv) % 2 == 0:
    sys.exit(__doc__)
for ref_path, cand_path in zip(sys.argv[1::2], sys.argv[2::2], strict=True):
    reference, candidate = load_results(ref_path), load_results(cand_path)
    keys = candidate[["scenario", "seed"]].drop_duplicates()
    reference = reference.merge(keys)
    controllers = sorted(set(candidate["controller"]))
    shipped = reference[reference["controller"].isin(["sumo", *controllers])]
    tagged = candidate.assign(controller=candidate["controller"] + " (candidate)")
    both = pd.concat([shipped, tagged], ignore_index=True)
    per = against_baseline(both)
    sumo_m = shipped[shipped["controller"] == "sumo"]["distance_m"].mean()
    print(f"## {Path(ref_path).name} against {Path(cand_path).name}\n")
    rows = []
    for name, group in both[both["controller"] != "sumo"].groupby("controller"):
        ok = group[group["status"] == "ok"]
        at_fault, _ = fault_flags(ok)
        p = per[per["controller"] == name]
        rows.append(
            {
                "controller": name,
                "episodes": len(ok),
                "collisions": int(ok["collision"].astype(bool).sum()),
                "at_fault": int(at_fault.sum()),
                "off_road": int(ok["off_road"].astype(bool).sum()),
                "mean_speed_mps": round(ok["mean_speed_mps"].mean(), 2),
                "distance_share": round(ok["distance_m"].mean() / sumo_m, 3),
                "scenarios_under_0.95": int((p["distance_share"] < 0.95).sum()),
                "intervention": round(ok["shield_active_frac"].mean(), 3),
                "freezing": int(p["freezing_episodes"].sum()),
            }
        )
    print(pd.DataFrame(rows).to_markdown(index=False), "\n")
    wide = per.pivot(
        index="scenario", columns="controller", values=["distance_share", "shield_active_frac"]
    )
    wide.columns = [
        f"{'share' if a == 'distance_share' else 'active'}: {c}" for a, c in wide.columns
    ]
    print(wide.round(3).to_markdown(), "\n")
