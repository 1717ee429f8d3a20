import sys, dataclasses, pandas as pd
from multiprocessing import Pool
from drl_safety.experiments.scenario import load_scenario
from drl_safety.experiments.runner import make_controller_for, make_env_for, run_episode
def one(args):
    path, seed, lagged, ctrl = args
    sc = load_scenario(path).for_seed(seed)
    sc = dataclasses.replace(sc, controller=dataclasses.replace(sc.controller, shield=dataclasses.replace(sc.controller.shield, lagged_lateral_model=lagged)))
    c = make_controller_for(sc, ctrl); env = make_env_for(sc, c)
    rec = run_episode(env, c, seed=seed); env.close()
    if isinstance(rec, tuple): rec = rec[0]
    return dict(scenario=sc.name, seed=seed, lagged=lagged, ctrl=ctrl, **{k: rec[k] for k in ("distance_m","mean_speed_mps","shield_active_frac","collision","off_road","max_lat_accel_mps2")})
if __name__ == "__main__":
    scs = sys.argv[1].split(","); seeds = range(int(sys.argv[2])); ctrls = sys.argv[3].split(",")
    jobs = [(p, s, l, c) for p in scs for s in seeds for l in (False, True) for c in ctrls]
    with Pool(2) as pool: rows = pool.map(one, jobs)
    d = pd.DataFrame(rows); d.to_csv(sys.argv[4], index=False)
    pd.set_option("display.width", 200)
    print(d.groupby(["ctrl","scenario","lagged"])[["distance_m","shield_active_frac","collision","off_road","max_lat_accel_mps2"]].mean().round(3).to_string())
