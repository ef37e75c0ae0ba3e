"""The navigation plant (Domain B), its builders and configs, and MPPI closed loops on it."""
from __future__ import annotations

import math
import time
from pathlib import Path

import numpy as np
import pytest
import torch
from omegaconf import OmegaConf
from torchrl.envs import TransformedEnv
from torchrl.envs.utils import check_env_specs

from torchrl_warmstart.envs.mpc_transform import MPCTransform
from torchrl_warmstart.infra.errors import ConfigError
from torchrl_warmstart.mpc import PreviousSolutionWarmStart, ZerosWarmStart
from torchrl_warmstart.problems.navigation.cost import NavCostWeights, navigation_step_cost
from torchrl_warmstart.problems.navigation.env import (NAV_STATE_FEATURES, NavigationEnv,
                                                       navigation_observation_size)
from torchrl_warmstart.problems.navigation.maps import NavMap, get_map
from torchrl_warmstart.problems.navigation.model import navigation_mppi
from torchrl_warmstart.problems.navigation.problem import NavigationProblem
from torchrl_warmstart.problems.navigation.quality import mppi_plan_quality
from torchrl_warmstart.problems.vehicle.dynamics import BicycleParams

CONF = Path(__file__).resolve().parents[3] / "conf"


# the navigation problem's builders, called the way the config groups are combined
def _problem(env_cfg, solver_cfg=None, expert_cfg=None):
    solver_cfg = solver_cfg if solver_cfg is not None else OmegaConf.load(CONF / "solver" / "mppi.yaml")
    return NavigationProblem(env_cfg, solver_cfg, expert_cfg)


def make_maps(names, env_cfg):
    p = _problem(env_cfg)
    return p.load_scenes(p.scene_names(names) if names in ("train", "test") else names)


def make_mppi_solver(solver_cfg, env_cfg, **overrides):
    return _problem(env_cfg, solver_cfg).make_solver(**overrides)


def make_mppi_expert(solver_cfg, env_cfg, expert_cfg):
    return _problem(env_cfg, solver_cfg, expert_cfg).make_expert()


def make_nav_plant(env_cfg, maps, seed=None, solver_cfg=None, **overrides):
    return _problem(env_cfg, solver_cfg).make_plant(maps, seed=seed, **overrides)


def make_nav_env(env_cfg, solver_cfg, maps, seed=None, solver=None):
    return _problem(env_cfg, solver_cfg).make_env(maps, seed=seed, solver=solver)

P0 = BicycleParams(dt=0.1, noise_std=0.0)  # noise-free plant for hand-computed checks


pytestmark = pytest.mark.usefixtures("one_torch_thread")


@pytest.fixture(scope="module")
def env_cfg():
    return OmegaConf.load(CONF / "env" / "nav.yaml")


@pytest.fixture(scope="module")
def solver_cfg():
    return OmegaConf.load(CONF / "solver" / "mppi.yaml")


@pytest.fixture(scope="module")
def train_maps(env_cfg):
    return make_maps("train", env_cfg)


def _box(x0, y0, x1, y1):
    return np.array([[x0, y0], [x1, y0], [x1, y1], [x0, y1]], dtype=np.float64)


def _road(obstacles=(), spawns=((0.0, 10.0, math.pi / 2),), goal=(0.0, 50.0), goal_radius=3.0):
    """A straight road along +y, half-width 4, 60 m long."""
    return NavMap("hand", "straight", np.array([[0.0, 0.0], [0.0, 60.0]]), 4.0,
                  [np.asarray(o) for o in obstacles], list(spawns), np.asarray(goal), goal_radius)


def _drive(env, action, n):
    td = env.reset()
    out = []
    for _ in range(n):
        td.set("action", torch.as_tensor(action, dtype=torch.float32))
        td = env.step(td)
        out.append(td["next"].clone())
        if td["next", "done"]:
            break
        td = td["next"]
    return out


# ---------------------------------------------------------------------------- specs
def test_specs_plant_and_transformed(train_maps):
    plant = NavigationEnv(train_maps, params=BicycleParams(dt=0.1), seed=0)
    check_env_specs(plant)
    assert plant.observation_spec["observation"].shape == (navigation_observation_size(16),)
    assert navigation_observation_size(16) == len(NAV_STATE_FEATURES) + 16
    solver = navigation_mppi(num_samples=32, params=BicycleParams(dt=0.1), seed=0)
    env = TransformedEnv(NavigationEnv(train_maps, params=BicycleParams(dt=0.1), seed=0),
                         MPCTransform(solver, reward_mode="plant"))
    check_env_specs(env)
    assert env.action_spec.shape == (25, 2)
    assert torch.allclose(env.action_spec.space.high[0],
                          torch.tensor(solver.u_scale, dtype=torch.float32))
    # the transform keeps the plant's reward: a rollout's rewards are the plant's formula
    r = env.rollout(3, PreviousSolutionWarmStart())
    assert r["next", "mpc", "solution"].shape == (3, 25, 2)
    assert r["next", "n_hits"].dtype == torch.int64 and r["next", "hit"].dtype == torch.bool


def test_mpc_query_is_the_current_problem_with_cached_tensors(train_maps):
    env = NavigationEnv(train_maps[:1], params=BicycleParams(dt=0.1), seed=0)
    td = env.rollout(2, break_when_any_done=False)[-1]["next"]
    q1 = env.mpc_query()
    env.rollout(1, auto_reset=False, tensordict=td)
    q2 = env.mpc_query()
    assert q1.map_tensors is q2.map_tensors  # the map's cached tensors: no per-step rebuild
    assert np.array_equal(q2.state, env.state_np)
    assert np.all(np.abs(q2.last_control) <= env.u_high)


# ---------------------------------------------------------------------------- resets
def test_seeded_reset_is_reproducible(train_maps):
    def picks(seed):
        env = NavigationEnv(train_maps, seed=seed)
        out = []
        for _ in range(12):
            td = env.reset()
            out.append((env.map_index, env.spawn_index, tuple(td["state"].tolist())))
        return out

    a, b, c = picks(3), picks(3), picks(4)
    assert a == b and a != c
    assert len({m for m, _, _ in a}) > 1 and {s for _, s, _ in a} == {0, 1}
    for m, s, st in a:  # a spawn pose, from rest
        x, y, yaw = train_maps[m].spawns[s]
        assert np.allclose(st, (x, y, yaw, 0.0), atol=1e-5)
    env = NavigationEnv(train_maps, seed=3)
    first = env.reset()["state"].clone()
    env.set_seed(3)
    assert torch.equal(env.reset()["state"], first)
    env.pin_start(2, 1)
    for _ in range(3):
        env.reset()
        assert (env.map_index, env.spawn_index) == (2, 1)
    with pytest.raises(IndexError):
        env.pin_start(7)


def test_random_start_is_collision_free(train_maps):
    env = NavigationEnv(train_maps, seed=0, random_start=True)
    for _ in range(20):
        td = env.reset()
        assert not td["hit"] and 0.0 <= float(td["state"][3]) <= env.v_ref
        # heading within 0.3 rad of the road (plus the bend between centerline segments)
        assert abs(float(td["observation"][3])) <= 0.45


# ---------------------------------------------------------------------------- observation
def test_observation_goal_ahead_and_wall_range():
    # a wall across the road 10 m ahead (front face at y = 20), the goal beyond it
    m = _road([_box(-3.0, 20.0, 1.0, 21.0)], spawns=[(-2.0, 10.0, math.pi / 2)],
              goal=(-2.0, 50.0))
    env = NavigationEnv(m, params=P0, v0=3.0, seed=0)
    obs = env.reset()["observation"]
    feat = dict(zip(NAV_STATE_FEATURES, obs[:8].tolist()))
    assert feat["v"] == pytest.approx(3.0) and feat["last_steer"] == 0.0
    assert feat["heading_error"] == pytest.approx(0.0, abs=1e-6)
    assert feat["lateral_offset"] == pytest.approx(2.0, abs=1e-5)  # left of the centerline
    assert feat["goal_distance"] == pytest.approx(40.0, abs=1e-4)
    assert feat["goal_cos"] == pytest.approx(1.0, abs=1e-6)  # straight ahead: bearing 0
    assert feat["goal_sin"] == pytest.approx(0.0, abs=1e-6)
    ranges = obs[8:]
    assert ranges.shape == (16,)
    assert ranges[0] == pytest.approx(10.0, abs=1e-4)  # the wall, straight ahead
    assert ranges[4] == pytest.approx(2.0, abs=1e-4)  # left border at x = -4 (beam 4: +90 deg)
    assert ranges[12] == pytest.approx(6.0, abs=1e-4)  # right border at x = +4
    assert ranges[8] == pytest.approx(15.0)  # behind: open road end, clipped to max_range


def test_observation_goal_to_the_left():
    m = _road(spawns=[(0.0, 10.0, 0.0)], goal=(0.0, 30.0))  # heading +x, goal at +y
    obs = NavigationEnv(m, params=P0, seed=0).reset()["observation"]
    assert obs[6] == pytest.approx(0.0, abs=1e-6) and obs[7] == pytest.approx(1.0, abs=1e-6)
    assert obs[3] == pytest.approx(-math.pi / 2, abs=1e-6)  # heading error: road along +y


# ---------------------------------------------------------------------------- hits and goal
def test_driving_into_an_obstacle_counts_hits_and_goes_on():
    m = _road([_box(-1.0, 20.0, 1.0, 22.0)])
    env = NavigationEnv(m, params=P0, v0=8.0, seed=0)
    steps = _drive(env, [0.0, 0.0], 20)  # 0.8 m per step: contact from y > 19 on
    hits = [bool(s["hit"]) for s in steps]
    n_hits = [int(s["n_hits"]) for s in steps]
    assert len(steps) == 20 and not any(bool(s["done"]) for s in steps)
    assert any(hits) and not hits[0]
    assert n_hits == list(np.cumsum(hits))  # every step in contact is counted
    assert n_hits[-1] >= 3
    first = hits.index(True)
    # the car is not moved back: it drives on through the obstacle
    assert float(steps[first + 1]["state"][1]) > float(steps[first]["state"][1])
    assert float(steps[first]["reward"]) < -100  # collision penalty of the MPPI cost
    env_t = NavigationEnv(m, params=P0, v0=8.0, seed=0, terminate_on_hit=True)
    steps_t = _drive(env_t, [0.0, 0.0], 20)
    assert len(steps_t) == first + 1
    last = steps_t[-1]
    assert bool(last["terminated"]) and bool(last["done"]) and not bool(last["goal_reached"])
    assert int(last["n_hits"]) == 1


def test_leaving_the_road_is_a_hit():
    m = _road(spawns=[(3.5, 10.0, math.pi / 2)])  # the disc (r = 1) crosses the border x = 4
    env = NavigationEnv(m, params=P0, seed=0)
    assert bool(env.reset()["hit"])
    assert int(_drive(env, [0.0, 0.0], 1)[0]["n_hits"]) == 1


def test_reaching_the_goal_terminates():
    m = _road(spawns=[(0.0, 40.0, math.pi / 2)], goal=(0.0, 50.0), goal_radius=3.0)
    env = NavigationEnv(m, params=P0, v0=8.0, seed=0, goal_bonus=10.0)
    steps = _drive(env, [0.0, 0.0], 30)
    last = steps[-1]
    assert len(steps) == 9  # y = 40 + 0.8 k reaches 47 at k = 9 (8.75)
    assert bool(last["goal_reached"]) and bool(last["terminated"]) and not bool(last["truncated"])
    assert not any(bool(s["goal_reached"]) for s in steps[:-1])
    assert float(last["progress"]) == pytest.approx(0.8, abs=1e-5)
    assert float(last["reward"]) > 10.0 - 1.0  # the bonus, minus small running costs


def test_truncation_at_max_steps():
    env = NavigationEnv(_road(), params=P0, seed=0, max_steps=5)
    steps = _drive(env, [0.0, 0.0], 10)  # from rest with no throttle: never arrives
    assert len(steps) == 5 and bool(steps[-1]["truncated"]) and not bool(steps[-1]["terminated"])


# ---------------------------------------------------------------------------- reward
def test_reward_formula_on_a_hand_computed_step():
    # an obstacle 1.2 m to the right of where the car will be: inside the 0.5 m margin
    m = _road([_box(1.2, 9.0, 3.0, 12.0)], spawns=[(0.0, 10.0, math.pi / 2)], goal=(0.0, 50.0))
    w = NavCostWeights()
    env = NavigationEnv(m, params=P0, v0=5.0, seed=0, cost_weights=w, v_ref=8.0,
                        progress_weight=2.0, goal_bonus=10.0)
    step = _drive(env, [0.2, 1.0], 1)[0]
    # next state: y = 10 + 5 * 0.1, v = 5 + 1 * 0.1; x stays 0 (heading +y)
    v1, y1 = 5.1, 10.5
    obstacle = ((1.0 + 0.5 - 1.2) / 0.5) ** 2  # squared hinge in the margin, no contact
    cost = 0.01 * 1.0 ** 2 + 0.1 * 0.2 ** 2 + 0.1 * (v1 - 8.0) ** 2 + 1.0 * obstacle + 0.0
    progress = 40.0 - (50.0 - y1)
    assert float(step["progress"]) == pytest.approx(progress, abs=1e-5)
    assert float(step["reward"]) == pytest.approx(-cost + 2.0 * progress, abs=1e-4)
    assert env.last_cost_terms["obstacle"] == pytest.approx(obstacle, abs=1e-6)
    # ... which is minus the MPPI running cost of the realized step, plus progress
    ref = navigation_step_cost(torch.tensor(env.state_np), torch.tensor([0.2, 1.0],
                               dtype=torch.float64), m.to_tensors(dtype=torch.float64), w, 8.0)
    assert float(step["reward"]) == pytest.approx(-float(ref) + 2.0 * progress, abs=1e-4)


# ---------------------------------------------------------------------------- builders, configs
def test_builders_from_the_config_groups(env_cfg, solver_cfg):
    assert [m.name for m in make_maps("test", env_cfg)] == list(env_cfg.test_maps)
    maps = make_maps(["straight_0"], env_cfg)
    solver = make_mppi_solver(solver_cfg, env_cfg)
    assert solver.model.params.dt == env_cfg.dt and solver.model.params.noise_std == env_cfg.noise_std
    assert solver.u_scale.tolist() == [env_cfg.steer_max, env_cfg.throttle_max]
    assert solver.model.weights.vehicle_radius == env_cfg.vehicle_radius
    expert = make_mppi_expert(solver_cfg, env_cfg, OmegaConf.load(CONF / "expert" / "mppi.yaml"))
    assert (expert.num_samples, expert.iterations) == (2000, 10)
    plant = make_nav_plant(env_cfg, maps, seed=0, solver_cfg=solver_cfg, terminate_on_hit=True)
    assert plant.terminate_on_hit and plant.v_ref == solver_cfg.v_ref
    env = make_nav_env(env_cfg, solver_cfg, maps, seed=0)
    assert env.action_spec.shape == (25, 2) and env.base_env.params.dt == env_cfg.dt
    assert env.transform.reward_mode == "plant"


def test_builders_reject_bad_keys(env_cfg, solver_cfg):
    with pytest.raises(ConfigError, match=r"\['beams'\].*allowed keys"):
        make_nav_plant(env_cfg, [], beams=8)
    with pytest.raises(ConfigError, match=r"\['max_evals'\]"):
        make_mppi_solver(solver_cfg, env_cfg, max_evals=100)
    with pytest.raises(ConfigError, match="solver.weights"):
        make_mppi_solver(OmegaConf.merge(solver_cfg, {"weights": {"wall": 1.0}}), env_cfg)
    with pytest.raises(ConfigError, match="vehicle_radius"):
        make_mppi_solver(OmegaConf.merge(solver_cfg, {"weights": {"vehicle_radius": 2.0}}),
                         env_cfg)
    with pytest.raises(ConfigError, match="reward_mode"):
        make_nav_env(env_cfg, OmegaConf.merge(solver_cfg, {"reward_mode": "time"}), [])
    with pytest.raises(ConfigError, match="env.reward"):
        make_nav_plant(env_cfg, [], reward={"bonus": 1.0})
    with pytest.raises(ConfigError, match="not found"):
        make_maps(["no_such_map"], env_cfg)
    with pytest.raises(ConfigError, match="expert"):
        make_mppi_expert(solver_cfg, env_cfg, {"max_evals": 400})
    with pytest.raises(ConfigError, match="navigation solver"):
        make_mppi_solver(OmegaConf.merge(solver_cfg, {"name": "cobyla"}), env_cfg)


@pytest.mark.parametrize("exp", ["nav_smoke", "nav_mppi"])
def test_experiment_configs_compose(exp):
    from hydra import compose, initialize_config_dir
    from hydra.core.global_hydra import GlobalHydra

    GlobalHydra.instance().clear()
    try:
        with initialize_config_dir(config_dir=str(CONF), version_base="1.3"):
            cfg = compose(config_name="train", overrides=[f"+exp={exp}", "data.dir=/tmp/nav"])
    finally:
        GlobalHydra.instance().clear()
    c = OmegaConf.to_container(cfg, resolve=True)
    assert c["exp_name"] == exp and c["env"]["name"] == "navigation"
    assert c["solver"]["name"] == "mppi" and c["expert"]["name"] == "mppi"
    assert c["eval"]["scenes"] == c["env"]["train_maps"]
    make_mppi_solver(c["solver"], c["env"])
    make_mppi_expert(c["solver"], c["env"], c["expert"])
    make_maps(list(c["env"]["train_maps"]) + list(c["env"]["test_maps"]), c["env"])


# ---------------------------------------------------------------------------- MPPI on the plant
def test_plan_quality_is_the_solves_plan_measure(train_maps):
    m = _road([_box(-1.0, 20.0, 1.0, 22.0)])
    solver = navigation_mppi(num_samples=64, params=P0, seed=0)
    from torchrl_warmstart.problems.navigation.query import NavigationQuery

    q = NavigationQuery.from_map(m, np.array([0.0, 10.0, math.pi / 2, 8.0]))
    straight = mppi_plan_quality(solver, q, np.zeros((25, 2)))
    assert straight >= 100  # the plan drives into the wall
    res = solver.solve(q, np.zeros((25, 2)))
    assert mppi_plan_quality(solver, q, res.solution) == pytest.approx(res.quality, rel=1e-4,
                                                                       abs=1e-4)
    assert mppi_plan_quality(solver, q, np.full((25, 2), np.nan)) == straight  # NaN -> 0


def test_closed_loop_with_previous_solution_makes_progress(env_cfg, solver_cfg, train_maps):
    env = make_nav_env(env_cfg, solver_cfg, [train_maps[0]], seed=0)
    r = env.rollout(40, PreviousSolutionWarmStart(), break_when_any_done=True)
    d0, d = float(r["observation"][0, 5]), r["next", "observation"][:, 5]
    assert len(r) == 40 and float(d[-1]) < d0 - 15.0  # 4 s from rest: well on the way
    assert float(r["next", "progress"].sum()) == pytest.approx(d0 - float(d[-1]), abs=1e-3)


def _episode(env_cfg, solver_cfg, nav_map, spawn, warm_start, seed=0):
    env = make_nav_env(env_cfg, solver_cfg, [nav_map], seed=seed)
    env.base_env.pin_start(0, spawn)
    policy = ZerosWarmStart(25) if warm_start == "zeros" else PreviousSolutionWarmStart()
    t0 = time.perf_counter()
    r = env.rollout(10_000, policy, break_when_any_done=True)  # ends by goal or max_steps
    nxt = r["next"]
    return {"steps": len(r), "goal": bool(nxt["goal_reached"][-1]),
            "hits": int(nxt["n_hits"][-1]), "steer_std": float(nxt["observation"][:, 1].std()),
            "solve_ms": float(nxt["mpc", "solve_time"].mean() * 1e3),
            "plan_obs_border_median": float(nxt["mpc", "quality"].median()),
            "wall_s": time.perf_counter() - t0}


@pytest.mark.slow
def test_measure_zeros_vs_previous_warm_start(env_cfg, solver_cfg, train_maps, capsys):
    """No assert: steps to the goal, hits and steering std on 2 train maps x 2 spawns."""
    rows = []
    for nav_map in (train_maps[0], train_maps[2]):
        for spawn in (0, 1):
            for ws in ("zeros", "previous"):
                res = _episode(env_cfg, solver_cfg, nav_map, spawn, ws)
                rows.append((nav_map.name, spawn, ws, res))
    with capsys.disabled():
        print(f"\nMPPI K={solver_cfg.num_samples} x {solver_cfg.iterations}, dt={env_cfg.dt}")
        for name, spawn, ws, r in rows:
            print(f"{name:10s} spawn {spawn} {ws:8s} steps {r['steps']:4d} goal {r['goal']!s:5s} "
                  f"hits {r['hits']:3d} steer_std {r['steer_std']:.3f} "
                  f"plan_obs+border median {r['plan_obs_border_median']:.3f} "
                  f"solve {r['solve_ms']:.1f} ms wall {r['wall_s']:.1f} s")


def test_navigation_evaluation_summary(env_cfg, solver_cfg, tmp_path):
    from torchrl_warmstart.evaluate import evaluate as evaluate_navigation

    cfg = {"env": OmegaConf.to_container(env_cfg), "solver": OmegaConf.to_container(solver_cfg),
           "tracks": ["straight_0"], "methods": ["zeros", "previous"], "caps": [32],
           "seeds": [0], "max_steps": 15, "save_records": True}
    summary = evaluate_navigation(cfg, tmp_path)
    agg = {a["method"]: a for a in summary["aggregate"]}
    assert set(agg) == {"zeros", "previous"} and agg["zeros"]["episodes"] == 2  # both spawns
    assert all(r["steps"] == 15 and r["n_evals_mean"] == 32 for r in summary["runs"])
    assert (tmp_path / "summary.json").is_file()
    assert (tmp_path / "episodes" / "straight_0" / "previous_cap32_spawn1_seed0.csv").is_file()
    again = evaluate_navigation({**cfg, "methods": ["previous"], "save_records": False},
                                tmp_path / "again")
    assert again["runs"][0]["return"] == pytest.approx(  # seeded: the same episode again
        next(r for r in summary["runs"] if r["method"] == "previous" and r["spawn"] == 0)["return"])
