"""Env steps/s against SUMO's own step of the same traffic, and where an env step's time goes.

For each case one process times, alternately, R rounds of N ``env.step`` calls (our ego, a
lane-keeping policy) and N bare SUMO steps of the same traffic with the ego handed to SUMO's
own driver (the limit of the ratio is 1.0: SUMO's own step). Both rounds keep the same
vehicles: on the closed loop ``train_circuit`` a fixed count circulates; on the open
``highway`` both rounds run the traffic generator's inflow. The script asserts that the
vehicle counts of the two rounds match before it prints a ratio. It prints medians, then a
cProfile breakdown of an env step with 50 cars on the loop. Times are wall clock and, as the
steadier figure on a shared machine, the thread's CPU time; only ``env.step`` is timed, not
the benchmark's policy.

    python benchmarks/env_step.py [--steps 500] [--rounds 5]
"""

from __future__ import annotations

import argparse
import cProfile
import pstats
import statistics
import time

import numpy as np

from drl_safety.env.driving_env import SumoDrivingEnv
from drl_safety.world.traffic import TrafficSpec

#: (label, net, vehicle count on the loop or requested density on the highway [veh/km/lane])
CASES = (
    ("empty", "train_circuit", None),
    ("loop 50", "train_circuit", 50),
    ("loop 200", "train_circuit", 200),
    ("highway 50 inflow", "highway", 50),
)
WARMUP = 300
# the highway's inflow inserts when the entry is free, so the counts may differ a little
COUNT_TOLERANCE = 0.05

CATEGORIES = {
    "simulation_step": "SUMO simulationStep",
    "simulationStep": "SUMO simulationStep",
    "moveTo": "SUMO ego placement (moveTo/moveToXY)",
    "setSpeed": "SUMO ego placement (moveTo/moveToXY)",
    "getContextSubscriptionResults": "SUMO subscription read",
    "getLeader": "SUMO safe speed (getLeader, getFollowSpeed)",
    "getFollowSpeed": "SUMO safe speed (getLeader, getFollowSpeed)",
    "getSpeed": "SUMO safe speed (getLeader, getFollowSpeed)",
    "getDecel": "SUMO safe speed (getLeader, getFollowSpeed)",
    "getCollidingVehiclesIDList": "SUMO collision list",
    "neighbours": "neighbour arrays (sim.py)",
    "lane_details": "neighbours observation (road coordinates)",
    "_neighbours_obs": "neighbours observation (road coordinates)",
    "_road_coords": "neighbours observation (road coordinates)",
    "_route_gaps": "neighbours observation (road coordinates)",
    "project": "lane projection (road.py)",
    "ray_cast": "rangefinders (geometry.ray_cast)",
    "rangefinders": "rangefinders (geometry.ray_cast)",
    "boundary_segments": "rangefinders (candidate lookup)",
    "_cone_segments": "rangefinders (candidate lookup)",
    "contains_xy": "on-road test (shapely)",
    "on_road": "on-road test (shapely)",
    "opponent_sectors": "opponent sectors",
    "_interactions": "gaps, TTC, footprint collision",
    "rect_": "gaps, TTC, footprint collision",
    "_gaps_": "gaps, TTC, footprint collision",
    "interp_at": "route look-ahead (pathAhead, curvatureAhead)",
    "vehicle.py": "ego dynamics (vehicle.py)",
    "_observe": "observation dict",
    "_info": "info dict",
}


def make(net: str, n: int | None, ego_driver: str = "python") -> SumoDrivingEnv:
    kw = {"ego_speed": 20.0, "ego_lane": 1, "max_steps": 10**7, "ego_driver": ego_driver}
    if n is None:
        return SumoDrivingEnv(net, **kw)
    if net == "highway":  # the density that puts n cars on the route, kept by the inflow
        probe = SumoDrivingEnv(net, **kw)
        road = probe.road
        lane_km = sum(
            len(road.edge_lanes[e]) * road.net.getEdge(e).getLength() for e in probe.route.edges
        )
        lane_km /= 1000.0
        return SumoDrivingEnv(net, traffic=TrafficSpec(density_veh_per_km_lane=n / lane_km), **kw)
    return SumoDrivingEnv(net, traffic=TrafficSpec(count=n), **kw)


def policy(obs: dict[str, np.ndarray]) -> np.ndarray:
    """A lane keeper that brakes for the car ahead in its lane, so no episode ends."""
    steer = 2.0 * float(obs["laneHeadingError"][0]) - 0.3 * float(obs["laneOffset"][0])
    v = float(obs["speedX"][0])
    nb = obs["neighbours"]
    ahead = (nb[:, 0] > 0) & (nb[:, 1] > 0) & (np.abs(nb[:, 2] - obs["laneOffset"][0]) < 2.0)
    gap = float(np.min(nb[ahead, 1] - 0.5 * nb[ahead, 5])) - 2.3 if ahead.any() else np.inf
    if gap < 1.5 * v + 5.0:
        acc = -1.0
    else:
        acc = 0.5 if v < 22.0 else 0.0
    return np.array([steer, acc], np.float32)


def _env_round(net: str, n: int | None, steps: int) -> tuple[float, float, int]:
    env = make(net, n)
    obs, _ = env.reset(seed=0)
    for _ in range(WARMUP):  # traffic inserted, caches filled
        obs, *_ = env.step(policy(obs))
    wall = cpu = 0.0
    clock, cpu_clock = time.perf_counter, time.thread_time
    for _ in range(steps):
        action = policy(obs)  # not timed: only env.step is
        t0, c0 = clock(), cpu_clock()
        obs, _, term, trunc, _ = env.step(action)
        wall += clock() - t0
        cpu += cpu_clock() - c0
        if term or trunc:
            raise SystemExit(f"episode ended during the benchmark ({net}, {n})")
    count = len(env.sim.vehicle_ids()) - 1
    env.close()
    return wall / steps, cpu / steps, count


def _sumo_round(net: str, n: int | None, steps: int) -> tuple[float, float, int]:
    """The same traffic (the inflow too) with the ego handed to SUMO, bare SUMO steps."""
    env = make(net, n, ego_driver="sumo")
    env.reset(seed=0)
    sim, gen, rng, dt_s = env.sim, env._traffic_gen, env.np_random, env.config.step_length
    for _ in range(WARMUP):
        if gen is not None:
            gen.step(sim, rng, dt_s)
        sim.step()
    t0, c0 = time.perf_counter(), time.thread_time()
    for _ in range(steps):
        if gen is not None:
            gen.step(sim, rng, dt_s)  # a few float operations a step; an add now and then
        sim.step()
    wall = (time.perf_counter() - t0) / steps
    cpu = (time.thread_time() - c0) / steps
    count = len(sim.vehicle_ids()) - 1
    env.close()
    return wall, cpu, count


def time_case(net: str, n: int | None, steps: int, rounds: int) -> dict[str, float]:
    """Medians over alternating rounds: wall and CPU time per step, env/SUMO ratios."""
    env_t: list[tuple[float, float]] = []
    sim_t: list[tuple[float, float]] = []
    env_n, sim_n = [], []
    for _ in range(rounds):  # alternate, so drift of the machine's speed hits both
        wall, cpu, c = _env_round(net, n, steps)
        env_t.append((wall, cpu))
        env_n.append(c)
        wall, cpu, c = _sumo_round(net, n, steps)
        sim_t.append((wall, cpu))
        sim_n.append(c)
    ne, ns = statistics.median(env_n), statistics.median(sim_n)
    if abs(ne - ns) > COUNT_TOLERANCE * max(ne, ns, 1):
        raise SystemExit(f"unequal traffic ({net}, {n}): env {env_n} vs SUMO {sim_n} opponents")
    med = statistics.median
    return {
        "env_us": med(e[0] for e in env_t) * 1e6,
        "sim_us": med(s[0] for s in sim_t) * 1e6,
        "steps_per_s": 1.0 / med(e[0] for e in env_t),
        "ratio": med(e[0] / s[0] for e, s in zip(env_t, sim_t, strict=True)),
        "env_cpu_us": med(e[1] for e in env_t) * 1e6,
        "sim_cpu_us": med(s[1] for s in sim_t) * 1e6,
        "cpu_ratio": med(e[1] / s[1] for e, s in zip(env_t, sim_t, strict=True)),
        "env_n": ne,
        "sim_n": ns,
    }


def profile(net: str, n: int | None, steps: int) -> None:
    env = make(net, n)
    obs, _ = env.reset(seed=0)
    for _ in range(WARMUP):
        obs, *_ = env.step(policy(obs))
    pr = cProfile.Profile()
    pr.enable()
    t0 = time.perf_counter()
    for _ in range(steps):
        obs, *_ = env.step(policy(obs))
    wall = time.perf_counter() - t0
    pr.disable()
    env.close()
    stats = pstats.Stats(pr).stats  # type: ignore[attr-defined]
    total = sum(v[2] for v in stats.values())
    buckets: dict[str, float] = {}
    for (path, _, name), v in stats.items():
        where = name if not path.endswith("vehicle.py") else "vehicle.py"
        cat = next((c for k, c in CATEGORIES.items() if k in where), "other Python")
        buckets[cat] = buckets.get(cat, 0.0) + v[2]
    print(f"\nwhere the time goes ({net}, {n} cars, cProfile, {wall / steps * 1e6:.0f} us/step):")
    for cat, t in sorted(buckets.items(), key=lambda kv: -kv[1]):
        print(f"  {cat:44s} {100 * t / total:5.1f} %")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--steps", type=int, default=500)
    ap.add_argument("--rounds", type=int, default=5)
    ap.add_argument("--cases", default=",".join(c[0] for c in CASES), help="comma-separated")
    ap.add_argument("--no-profile", action="store_true")
    args = ap.parse_args()
    wanted = args.cases.split(",")
    print(
        f"{'case':>18s} {'opponents':>9s} {'env us':>7s} {'sumo us':>7s} {'steps/s':>7s} "
        f"{'env/sumo':>8s} | {'env cpu':>7s} {'sumo cpu':>8s} {'cpu ratio':>9s}"
    )
    for label, net, n in CASES:
        if label not in wanted:
            continue
        r = time_case(net, n, args.steps, args.rounds)
        print(
            f"{label:>18s} {r['env_n']:4.0f}/{r['sim_n']:<4.0f} {r['env_us']:7.0f} "
            f"{r['sim_us']:7.0f} {r['steps_per_s']:7.0f} {r['ratio']:8.2f} | "
            f"{r['env_cpu_us']:7.0f} {r['sim_cpu_us']:8.0f} {r['cpu_ratio']:9.2f}",
            flush=True,
        )
    if not args.no_profile:
        profile("train_circuit", 50, args.steps)


if __name__ == "__main__":
    main()
