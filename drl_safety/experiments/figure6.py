"""The paper's Figure 6, reproduced: four situations, and the commands of DDPG, tracking, APF.

``python -m drl_safety.figure6 [--out results/figure6] [--policy DIR] [--seed 0]`` runs the
scenarios ``scenarios/fig6{a,b,c,d}_*.toml`` with the blend (eqs 11-13), records every
component's steering and acceleration command per step, and writes:

- ``fig6_commands.png``: steering (Fig 6e) and acceleration (Fig 6f) of DDPG, path tracking,
  APF and the blend against time, one column per situation, the snapshot instant marked;
- ``fig6_snapshots.png``: a top-down picture of each situation at that instant (Fig 6a-d);
- ``fig6_commands.csv`` / ``.md``: the commands at the snapshot instants (the bars of 6e/6f).
"""

from __future__ import annotations

import argparse
import sys
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pandas as pd

from drl_safety.controllers import Controller
from drl_safety.controllers.blend import Blend
from drl_safety.controllers.shield import Shield, ShieldConfig
from drl_safety.errors import DrlSafetyError
from drl_safety.experiments.runner import controller_commands, make_controller_for, make_env_for
from drl_safety.experiments.scenario import Scenario, load_scenario
from drl_safety.io import atomic_path, atomic_write_text, write_frame_atomic
from drl_safety.paths import SCENARIO_DIR

# (key, scenario file, title, snapshot time [s]; None: where DDPG steers hardest)
SITUATIONS: tuple[tuple[str, str, str, float | None], ...] = (
    ("a", "fig6a_curve.toml", "curve, no opponent", None),
    ("b", "fig6b_opponent_ahead.toml", "one opponent ahead", 2.0),
    ("c", "fig6c_opponent_rear_left.toml", "one opponent close, rear left", 0.5),
    ("d", "fig6d_curve_two_opponents.toml", "curve, two opponents, off centre", 0.2),
)
COMPONENTS = ("learning", "tracking", "apf", "blend", "shield")
LABELS = {
    "learning": "DDPG",
    "tracking": "Path tracking",
    "apf": "APF",
    "blend": "Blend",
    "shield": "Blend + RSS shield (shadow)",
}


@dataclass
class Situation:
    """One situation's per-step commands and the snapshot picture."""

    key: str
    title: str
    trace: pd.DataFrame  # t_s and <component>_steer / _accel columns, lane offset, ...
    snapshot_step: int
    frame: np.ndarray  # (H, W, 3) uint8


def _snapshot_step(trace: pd.DataFrame, at_s: float | None) -> int:
    """The step to show: the one nearest ``at_s``, or where DDPG steers hardest."""
    if at_s is None:
        return int(np.argmax(np.abs(trace["learning_steer"].to_numpy())))
    return int(np.argmin(np.abs(trace["t_s"].to_numpy() - at_s)))


class _Replay:
    """An inner controller that returns the action it was given (for the shadow shield)."""

    name = "blend"

    def __init__(self) -> None:
        self.action = np.zeros(2, dtype=np.float32)

    def reset(self, seed: int | None = None) -> None:
        """Nothing to reset."""

    def act(self, obs: object) -> np.ndarray:
        """The blend's action of this step."""
        return self.action


def run_situation(
    scenario: Scenario,
    controller: Controller,
    seed: int,
    key: str,
    title: str,
    at_s: float | None = None,
) -> Situation:
    """Run one situation with ``controller`` (a Blend), recording commands and frames.

    The ``shield`` line is what the safety layer (``blend+shield``) would command on the same
    observations, computed alongside without acting: the episode is the blend's, as in the
    paper, and the line shows where and how the layer would have overridden it.
    """
    replay = _Replay()
    shadow = Shield(replay, ShieldConfig(), scenario.vehicle, step_length_s=scenario.step_length_s)
    env = make_env_for(scenario, controller)
    env.render_mode = "rgb_array"
    frames: list[np.ndarray] = []
    rows: list[dict[str, float]] = []
    try:
        controller.reset(seed)
        shadow.reset(seed)
        obs, info = env.reset(seed=seed)
        for _ in range(scenario.max_steps):
            action = controller.act(obs)
            cmds = dict(controller_commands(controller) or {})
            replay.action = action
            cmds["shield"] = shadow.act(obs)
            obs, _, term, trunc, info = env.step(action)
            row = {
                "t_s": info["sim_time_s"],
                "lane_offset_m": info["lane_offset_m"],
                "min_gap_m": info["min_gap_m"],
                "speed_mps": info["speed_mps"],
                "nearest_opponent_m": float(np.min(obs["opponents"])),
            }
            for comp in COMPONENTS:
                v = np.asarray(cmds.get(comp, (np.nan, np.nan)), dtype=float)
                row[f"{comp}_steer"], row[f"{comp}_accel"] = float(v[0]), float(v[1])
            rows.append(row)
            frame = env.render()
            assert frame is not None
            frames.append(frame)
            if term or trunc:
                break
    finally:
        env.close()
    trace = pd.DataFrame(rows)
    k = _snapshot_step(trace, at_s)
    return Situation(key, title, trace, k, frames[k])


def run_figure6(
    learning: Controller | None = None,
    *,
    policy_path: str | None = None,
    seed: int = 0,
    scenario_dir: Path = SCENARIO_DIR,
) -> list[Situation]:
    """Run the four situations with the paper's blend; ``learning`` defaults to DDPG."""
    out = []
    for key, fname, title, at_s in SITUATIONS:
        sc = load_scenario(scenario_dir / fname)
        if learning is None:
            ctrl = make_controller_for(sc, "blend", policy_path=policy_path)
        else:
            ctrl = Blend(
                learning,
                weights=sc.controller.blend,
                apf=sc.controller.apf,
                tracking=sc.controller.tracking,
            )
        out.append(run_situation(sc, ctrl, seed, key, title, at_s))
    return out


def snapshot_table(situations: Sequence[Situation]) -> pd.DataFrame:
    """Commands of each component at each situation's snapshot instant."""
    rows = []
    for s in situations:
        r = s.trace.iloc[s.snapshot_step]
        row = {
            "situation": s.key,
            "title": s.title,
            "t_s": r["t_s"],
            "lane_offset_m": r["lane_offset_m"],
            "nearest_opponent_m": r["nearest_opponent_m"],
        }
        for comp in COMPONENTS:
            row[f"{comp}_steer"] = r[f"{comp}_steer"]
            row[f"{comp}_accel"] = r[f"{comp}_accel"]
        rows.append(row)
    return pd.DataFrame(rows)


def plot(situations: Sequence[Situation], out: Path) -> tuple[Path, Path]:
    """Write the command plot (Fig 6e, 6f) and the snapshot panel (Fig 6a-d)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    n = len(situations)
    fig, axes = plt.subplots(2, n, figsize=(4.2 * n, 6.2), sharex="col", squeeze=False)
    colors = {
        "learning": "tab:blue",
        "tracking": "tab:green",
        "apf": "tab:red",
        "blend": "black",
        "shield": "tab:orange",
    }
    for j, s in enumerate(situations):
        t = s.trace["t_s"].to_numpy()
        for i, what in enumerate(("steer", "accel")):
            ax = axes[i, j]
            for comp in COMPONENTS:
                ax.plot(
                    t,
                    s.trace[f"{comp}_{what}"],
                    label=LABELS[comp],
                    color=colors[comp],
                    lw=1.8 if comp in ("blend", "shield") else 1.2,
                    ls={"blend": "--", "shield": ":"}.get(comp, "-"),
                )
            ax.axvline(t[s.snapshot_step], color="0.6", lw=0.8)
            ax.set_ylim(-1.05, 1.05)
            ax.grid(alpha=0.3)
            if j == 0:
                ax.set_ylabel(
                    "steering command (+ left)"
                    if what == "steer"
                    else "acceleration command (- brake)"
                )
            if i == 0:
                ax.set_title(f"({s.key}) {s.title}", fontsize=10)
            else:
                ax.set_xlabel("time [s]")
    axes[0, 0].legend(fontsize=8, loc="best")
    fig.suptitle(
        "Figure 6 (e, f) reproduced: commands of DDPG, path tracking and APF (weights 0.4/0.3/0.3),"
        " and what the RSS shield would command"
    )
    fig.tight_layout()
    cmd_png = out / "fig6_commands.png"
    _save(fig, cmd_png)
    plt.close(fig)

    fig, axes2 = plt.subplots(1, n, figsize=(3.6 * n, 3.9), squeeze=False)
    for j, s in enumerate(situations):
        ax = axes2[0, j]
        ax.imshow(s.frame)
        ax.set_axis_off()
        ax.set_title(
            f"({s.key}) {s.title}\nt = {s.trace['t_s'].iloc[s.snapshot_step]:.1f} s", fontsize=9
        )
    fig.tight_layout()
    snap_png = out / "fig6_snapshots.png"
    _save(fig, snap_png)
    plt.close(fig)
    return cmd_png, snap_png


def _save(fig: object, path: Path) -> None:
    with atomic_path(path) as tmp:
        fig.savefig(tmp, dpi=110, format="png")  # type: ignore[attr-defined]


def _write_table(df: pd.DataFrame, out: Path) -> None:
    write_frame_atomic(df, out / "fig6_commands.csv")
    atomic_write_text(out / "fig6_commands.md", df.to_markdown(index=False, floatfmt=".3f"))


def write_outputs(situations: Sequence[Situation], out: Path) -> list[Path]:
    """Write the table (CSV, Markdown) and both plots into ``out``; return their paths."""
    out.mkdir(parents=True, exist_ok=True)
    _write_table(snapshot_table(situations), out)
    cmd_png, snap_png = plot(situations, out)
    return [out / "fig6_commands.csv", out / "fig6_commands.md", cmd_png, snap_png]


def main(argv: Sequence[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="python -m drl_safety.figure6", description=__doc__)
    ap.add_argument("--out", default="results/figure6", help="output folder")
    ap.add_argument("--policy", default=None, help="DDPG policy folder (default: shipped)")
    ap.add_argument("--seed", type=int, default=0)
    args = ap.parse_args(argv)
    out = Path(args.out)
    try:
        situations = run_figure6(policy_path=args.policy, seed=args.seed)
    except DrlSafetyError as err:
        print(f"error: {err}", file=sys.stderr)
        return 2
    csv_path, _, cmd_png, snap_png = write_outputs(situations, out)
    print(snapshot_table(situations).to_markdown(index=False, floatfmt=".3f"))
    print(f"wrote {cmd_png}, {snap_png}, {csv_path}")
    return 0
