"""LaMCTS-parameter objective (appendix F.4): closed-loop linear policies on the navigation tasks."""

from __future__ import annotations

from typing import Any

import numpy as np
import pytest

import lap3
from lap3.envs.nav.render import background, render_frames
from lap3.envs.nav.sim import NavSim
from lap3.latents.nav_cnn import CNNFeaturizer, cnn_output_shape
from lap3.optimizers.presets import lamcts_options
from lap3.tasks.nav_policy import POLICY_SIGMA, NavPolicyObjective, nav_transition

TASKS = ("MazeS3", "FourRooms", "SelectObj")


def step_loop(obj: NavPolicyObjective, w: np.ndarray) -> dict[str, Any]:
    """The reference: one policy, one NavSim.step at a time."""
    sim = obj.sim
    st = sim.initial_state()
    pos, head, acts, ret = [st.pos], [st.heading], [], 0.0
    while not st.done:
        a = obj.policy_actions(w[None], obj.state_features(st.pos[None], np.array([st.heading])))[0]
        st, r, _, _, _ = sim.step(st, a)
        ret += r
        pos.append(st.pos)
        head.append(st.heading)
        acts.append(a)
    return {"pos": np.array(pos), "head": np.array(head), "actions": np.array(acts), "return": ret,
            "success": st.success, "t": st.t}


def assert_matches_loop(obj: NavPolicyObjective, X: np.ndarray) -> Any:
    ro, actions = obj.rollout(X)
    W = obj.weights(X)
    for b in range(len(X)):
        ref = step_loop(obj, W[b])
        n = len(ref["pos"])
        np.testing.assert_array_equal(ro.positions[b, :n], ref["pos"])
        np.testing.assert_array_equal(ro.headings[b, :n], ref["head"])
        np.testing.assert_array_equal(actions[b, : n - 1], ref["actions"])
        assert ro.returns[b] == ref["return"] and ro.success[b] == ref["success"] and ro.end_t[b] == ref["t"]
        assert ro.alive[b, :n].all() and not ro.alive[b, n:].any()
        held = np.broadcast_to(ref["pos"][-1], (len(ro.positions[b]) - n, 2))
        np.testing.assert_array_equal(ro.positions[b, n:], held)
    # the actions taken, executed open-loop by the simulator, give the same episodes
    op = obj.sim.rollout(obj.sim.initial_state(), actions, record_every=20)
    np.testing.assert_array_equal(op.positions, ro.positions)
    np.testing.assert_array_equal(op.returns, ro.returns)
    np.testing.assert_array_equal(op.alive, ro.alive)
    return ro


@pytest.mark.parametrize("task", TASKS)
def test_state_policy_rollout_equals_step_loop(task: str) -> None:
    obj = NavPolicyObjective(task, 3, "state")
    X = 2.0 * obj.space.sample_init(np.random.default_rng(1), 6)  # wide: collisions and fixed points
    assert_matches_loop(obj, X)


def test_cnn_policy_rollout_equals_step_loop() -> None:
    obj = NavPolicyObjective("MazeS3", 2, "cnn")
    assert_matches_loop(obj, obj.space.sample_init(np.random.default_rng(0), 3))


def test_goal_reaching_policy_ends_early_like_the_simulator() -> None:
    # Seed 0: the goal is straight ahead, behind a wall but within the success radius from the
    # near side of it; a bias-only policy heading there at 0.3 of full speed reaches it.
    obj = NavPolicyObjective("MazeS3", 0, "state")
    d = obj.layout.goals[0] - obj.layout.start
    d = 0.3 * d / np.abs(d).max()
    w = np.zeros((obj.n_features + 1, 2))
    w[-1] = [np.arctanh(d[1]), np.arctanh(d[0])]  # (a0, a1) move (dz, dx)
    ro = assert_matches_loop(obj, w.ravel()[None])
    assert ro.success[0] and ro.end_t[0] < obj.horizon
    assert ro.returns[0] == pytest.approx(1.0 - 0.2 * ro.end_t[0] / obj.horizon)
    expected = {"success": 1.0, "return": float(ro.returns[0]), "end_t": float(ro.end_t[0])}
    assert obj.outcome(w.ravel()) == expected
    plan = obj.plan(w.ravel())
    assert plan.shape == (obj.horizon, 2) and not plan[ro.end_t[0]:].any()


def test_selectobj_is_solved_by_a_constant_direction() -> None:
    """Appendix F.4: SelectObj "can be trivially solved by simply moving in the same correct
    direction at every step (toward the far goal)": a bias-only policy."""
    obj = NavPolicyObjective("SelectObj", 5, "state")
    start, far = obj.layout.start, obj.layout.goals[1]
    travel = (far - start) * (1.0 - 0.5 / np.linalg.norm(far - start))  # stop half a unit short
    per_step = travel / (obj.horizon * obj.layout.step_size)  # (dx, dz) / (s T) = tanh(a1), tanh(a0)
    w = np.zeros((obj.n_features + 1, 2))
    w[-1] = [np.arctanh(per_step[1]), np.arctanh(per_step[0])]
    out = obj.outcome(w.ravel())
    assert out["success"] == 1.0 and out["return"] > 0


def test_nav_transition_is_the_simulators_rule() -> None:
    sim = NavSim.from_task("FourRooms", 4)
    st = sim.initial_state()
    a = 3.0 * np.random.default_rng(0).standard_normal((64, 1, 2))
    ro = sim.rollout(st, a, record_every=1)
    new = nav_transition(sim.layout, np.broadcast_to(st.pos, (64, 2)).copy(), a[:, 0])
    np.testing.assert_array_equal(new, ro.positions[:, 1])


@pytest.mark.parametrize("task", TASKS)
def test_feature_sizes(task: str) -> None:
    st = NavPolicyObjective(task, 1, "state")
    assert st.n_features == 4 and st.dim == 10 and st.space.dim == 10 and st.space.sigma0 == POLICY_SIGMA
    cnn = NavPolicyObjective(task, 1, "cnn")
    bg = background(cnn.layout)
    k = int(np.prod(cnn_output_shape(1, bg.shape[0], bg.shape[1])))  # one frame through the CNN
    assert cnn.n_features == k == CNNFeaturizer.from_layout(cnn.layout).n_features(1)
    assert cnn.dim == 2 * (k + 1)
    pos = np.broadcast_to(cnn.layout.start, (3, 2)).copy()
    for obj in (st, cnn):
        assert obj.state_features(pos, np.zeros(3)).shape == (3, obj.n_features)
        assert obj.weights(np.zeros(obj.dim)).shape == (1, obj.n_features + 1, 2)


def test_state_features_values() -> None:
    obj = NavPolicyObjective("FourRooms", 0, "state")
    phi = obj.state_features(np.array([[-7.0, 7.0], [0.0, 3.5]]), np.array([0.0, np.pi / 2]))
    np.testing.assert_allclose(phi, [[-1.0, 1.0, 0.0, 1.0], [0.0, 0.5, 1.0, 0.0]], atol=1e-15)


def test_cnn_features_are_the_exact_frame_encodings_cached() -> None:
    obj = NavPolicyObjective("MazeS3", 1, "cnn")
    rng = np.random.default_rng(2)
    pos = rng.uniform(0.5, 9.0, (12, 2))
    head = rng.uniform(-np.pi, np.pi, 12)
    phi = obj.state_features(pos, head)
    feat = CNNFeaturizer.from_layout(obj.layout, seed=1)
    raw = (feat.encode(render_frames(obj.layout, pos, head)[:, None]).astype(float)
           - feat.encode(background(obj.layout)[None, None].copy()).astype(float))
    scale = np.linalg.norm(raw, axis=1) / np.linalg.norm(phi, axis=1)
    np.testing.assert_allclose(phi * scale[:, None], raw, rtol=1e-12, atol=1e-12)  # one common scale
    np.testing.assert_allclose(scale, scale[0], rtol=1e-12)
    seen = obj.cache_stats["encoded"]
    np.testing.assert_array_equal(obj.state_features(pos[::-1], head[::-1]), phi[::-1])
    assert obj.cache_stats["encoded"] == seen  # all hits
    heads = np.linspace(-np.pi, np.pi, 16, endpoint=False)
    start = np.broadcast_to(obj.layout.start, (16, 2)).copy()
    assert np.linalg.norm(obj.state_features(start, heads), axis=1).mean() == pytest.approx(1.0)


@pytest.mark.parametrize("features", ["state", "cnn"])
def test_deterministic_and_row_independent(features: str) -> None:
    a = NavPolicyObjective("SelectObj", 7, features)
    b = NavPolicyObjective("SelectObj", 7, features)
    X = a.space.sample_init(np.random.default_rng(3), 4)
    ra, fa = a(X)
    assert fa is None
    np.testing.assert_array_equal(ra, b(X)[0])
    np.testing.assert_array_equal(ra, a(X)[0])
    np.testing.assert_array_equal(ra[2:3], b(X[2:3])[0])


def test_bad_input_raises() -> None:
    with pytest.raises(ValueError, match="task"):
        NavPolicyObjective("Maze", 0)
    with pytest.raises(ValueError, match="features"):
        NavPolicyObjective("MazeS3", 0, "pixels")
    with pytest.raises(ValueError, match="sigma0"):
        NavPolicyObjective("MazeS3", 0, sigma0=0.0)
    obj = NavPolicyObjective("MazeS3", 0)
    with pytest.raises(ValueError, match=r"X: expected shape \(B, 10\)"):
        obj(np.zeros((2, 11)))
    with pytest.raises(ValueError, match="finite"):
        obj(np.full((1, 10), np.inf))
    with pytest.raises(ValueError, match="pos, heading"):
        obj.state_features(np.zeros((2, 3)), np.zeros(2))


def test_lamcts_parameter_short_run() -> None:
    obj = NavPolicyObjective("SelectObj", 0, "state")
    res = lap3.maximize(obj, obj.space, 60, method="lamcts", seed=0, vectorized=True, batch_size=20,
                        **lamcts_options("nav", "SelectObj"))
    assert res.nfev == 60 and res.x.shape == (obj.dim,)
    assert obj.outcome(res.x)["return"] == pytest.approx(res.fun)


def test_policy_search_task_runs_as_a_planning_trial() -> None:
    """Table 10's cells: policy weights searched through the runner's planning-trial path."""
    from lap3.runner.execute import Job, run_trial
    from lap3.runner.experiments import Setting
    from lap3.tasks import make_task
    from lap3.tasks.nav_policy import PolicySearchTask

    task = make_task("SelectObj-policy", seed=1, features="state")
    assert isinstance(task, PolicySearchTask) and task.horizon == task.objective.dim == 10
    s = Setting("SelectObj-policy", (("features", "state"),), "random", (), 40, "RS-parameter", "SelectObj")
    out = run_trial(Job(s, 1))
    assert out.nfev == 40 and set(out.metrics) >= {"success", "return"}
    assert out.metrics == run_trial(Job(s, 1)).metrics  # deterministic
    with pytest.raises(ValueError, match="policy"):
        PolicySearchTask.from_name("SelectObj")
