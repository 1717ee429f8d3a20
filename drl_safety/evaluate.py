"""``python -m drl_safety.evaluate --controller ddpg --net train_circuit --episodes 5 ...``.

Runs a controller (any name of ``drl_safety.controllers.CONTROLLER_NAMES``) for a number of
episodes on one network, prints a summary and optionally writes one CSV row per episode. The
metrics are those of the batch runs (``drl_safety.experiments.metrics``); episode ``i`` uses seed
``--seed + i``.

Watching: ``--video out.gif`` (or ``.mp4``) records each episode headless
(:class:`drl_safety.env.render.EpisodeRecorder`; with several episodes ``out_ep0.gif``,
``out_ep1.gif``, ...); ``--gui`` runs the same episodes in ``sumo-gui`` through TraCI
(:mod:`drl_safety.world.gui`), with a clear error where there is no display.
"""

from __future__ import annotations

import argparse
import sys
from collections.abc import Iterator, Sequence
from contextlib import contextmanager
from functools import partial
from pathlib import Path
from typing import Any

import pandas as pd
from tabulate import tabulate

from drl_safety.controllers import CONTROLLER_NAMES, make_controller
from drl_safety.env.driving_env import SumoDrivingEnv
from drl_safety.env.render import EpisodeRecorder, check_video_path
from drl_safety.errors import DrlSafetyError
from drl_safety.experiments.metrics import METRIC_FIELDS
from drl_safety.experiments.runner import run_episode, sumo_driver_options
from drl_safety.io import write_frame_atomic

#: Columns of the summary printed per episode.
SUMMARY_FIELDS = (
    "episode",
    "seed",
    "termination",
    "steps",
    "distance_m",
    "mean_speed_mps",
    "laps",
    "off_road",
    "collision",
    "red_light_entries",
)


def build_parser() -> argparse.ArgumentParser:
    """Command-line parser."""
    p = argparse.ArgumentParser(
        prog="python -m drl_safety.evaluate", description="Evaluate a controller on a network."
    )
    p.add_argument("--controller", required=True, choices=CONTROLLER_NAMES)
    p.add_argument(
        "--policy",
        type=Path,
        default=None,
        help="DDPG policy folder for ddpg/blend/adaptive (default: the shipped one)",
    )
    p.add_argument("--net", default="train_circuit", help="builtin network name or .net.xml path")
    p.add_argument("--route-file", type=Path, default=None, help="SUMO route file (traffic)")
    p.add_argument(
        "--additional",
        type=Path,
        action="append",
        default=[],
        help="SUMO additional file (e.g. the vTypes a route file uses); repeatable",
    )
    p.add_argument(
        "--begin-s",
        type=float,
        default=None,
        help="simulation start [s] (default: the route file's earliest departure, else 0)",
    )
    p.add_argument(
        "--ego-route",
        default=None,
        help="edge ids of the ego route, separated by commas or spaces; ids starting with '-' "
        "(OpenStreetMap's) work as --ego-route=-1#0,2#1 or --ego-route -1#0,2#1",
    )
    p.add_argument(
        "--ego-lane",
        type=int,
        default=None,
        help="start lane: SUMO's lane index (0 = rightmost, sidewalks counted; default: the "
        "rightmost lane a passenger car may use)",
    )
    p.add_argument("--ego-speed", type=float, default=0.0, help="start speed [m/s]")
    p.add_argument("--episodes", type=int, default=1)
    p.add_argument("--max-steps", type=int, default=1000, help="time limit per episode [steps]")
    p.add_argument("--seed", type=int, default=0, help="seed of the first episode")
    p.add_argument("--out", type=Path, default=None, help="CSV with one row per episode")
    p.add_argument(
        "--video",
        type=Path,
        default=None,
        help="record each episode headless to this .gif or .mp4 (several episodes: NAME_epI)",
    )
    p.add_argument(
        "--video-every", type=int, default=1, help="keep every N-th step as a frame (default 1)"
    )
    p.add_argument(
        "--gui", action="store_true", help="run the episodes in sumo-gui (TraCI; needs a display)"
    )
    p.add_argument(
        "--gui-delay-ms",
        type=int,
        default=100,
        help="sumo-gui delay per step [ms] (100: real time)",
    )
    return p


#: Options whose value may start with "-" (OpenStreetMap edge ids such as "-173169611#0").
DASH_VALUE_OPTIONS = ("--ego-route",)


def parse_edge_list(text: str) -> list[str]:
    """Edge ids separated by commas and/or whitespace."""
    return [e for e in text.replace(",", " ").split() if e]


def join_dash_values(argv: Sequence[str], options: Sequence[str] = DASH_VALUE_OPTIONS) -> list[str]:
    """``argv`` with ``OPT VALUE`` written ``OPT=VALUE`` for the ``options`` whose next token
    starts with "-": argparse would take such a value (an OSM edge id) for an option."""
    out: list[str] = []
    tokens = list(argv)
    i = 0
    while i < len(tokens):
        tok = tokens[i]
        nxt = tokens[i + 1] if i + 1 < len(tokens) else ""
        if tok in options and nxt.startswith("-") and not nxt.startswith("--"):
            out.append(f"{tok}={nxt}")
            i += 2
            continue
        out.append(tok)
        i += 1
    return out


def video_paths(path: Path | None, episodes: int) -> list[Path | None]:
    """The video file of each episode: ``path`` itself for one, ``STEM_epI.SUFFIX`` for more."""
    if path is None:
        return [None] * episodes
    check_video_path(path)
    if episodes == 1:
        return [path]
    return [path.with_name(f"{path.stem}_ep{i}{path.suffix}") for i in range(episodes)]


@contextmanager
def _backend(args: argparse.Namespace) -> Iterator[None]:
    """sumo-gui through TraCI with ``--gui`` (display checked first), else libsumo."""
    if not args.gui:
        yield
        return
    from drl_safety.world.gui import traci_backend

    with traci_backend(delay_ms=args.gui_delay_ms):
        yield


def evaluate(args: argparse.Namespace) -> pd.DataFrame:
    """Run the episodes described by ``args``; one row per episode."""
    if args.episodes < 1:
        raise ValueError(f"--episodes must be >= 1, got {args.episodes}")
    if args.video_every < 1:
        raise ValueError(f"--video-every must be >= 1, got {args.video_every}")
    videos = video_paths(args.video, args.episodes)
    if args.gui:
        from drl_safety.world.gui import require_display

        require_display()  # before anything is built
    controller = make_controller(args.controller, policy_path=args.policy)
    env = SumoDrivingEnv(
        net_file=args.net,
        route_file=args.route_file,
        ego_route=None if args.ego_route is None else parse_edge_list(args.ego_route),
        ego_lane=args.ego_lane,
        begin_s=args.begin_s,
        sumo_args=("-a", ",".join(str(a) for a in args.additional)) if args.additional else (),
        ego_speed=args.ego_speed,
        max_steps=args.max_steps,
        **sumo_driver_options(controller),
    )
    rows: list[dict[str, Any]] = []
    with _backend(args):
        try:
            for episode, video in enumerate(videos):
                seed = args.seed + episode
                rec = EpisodeRecorder(
                    caption=f"{args.controller} seed {seed}", every=args.video_every
                )
                record, _ = run_episode(
                    env,
                    controller,
                    seed=seed,
                    observer=None if video is None else partial(rec.capture, env),
                )
                rows.append(
                    {"episode": episode, "seed": seed, "controller": args.controller, **record}
                )
                if video is not None:
                    rec.save(video, fps=1.0 / (env.config.step_length * args.video_every))
                    print(f"wrote {video} ({len(rec.frames)} frames)")
        finally:
            env.close()  # inside the backend: a TraCI simulation is closed through TraCI
    return pd.DataFrame(rows, columns=["episode", "seed", "controller", *METRIC_FIELDS])


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point; returns the exit code."""
    args = build_parser().parse_args(join_dash_values(sys.argv[1:] if argv is None else argv))
    try:
        table = evaluate(args)
    except (DrlSafetyError, ValueError) as err:
        print(f"error: {err}", file=sys.stderr)
        return 2
    print(
        tabulate(
            table[list(SUMMARY_FIELDS)],
            headers="keys",
            tablefmt="github",
            showindex=False,
            floatfmt=".2f",
        )
    )
    print(
        f"{args.controller}: {len(table)} episodes, mean distance {table['distance_m'].mean():.1f}"
        f" m, mean speed {table['mean_speed_mps'].mean():.2f} m/s, off-road "
        f"{int(table['off_road'].sum())}, collisions {int(table['collision'].sum())}, "
        f"red-light entries {int(table['red_light_entries'].sum())}"
    )
    if args.out is not None:
        write_frame_atomic(table, args.out)
        print(f"wrote {args.out}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
