"""Every registered task env: observation modes, seeding, random actions, physics-based evaluate()."""

import numpy as np
import pytest

from atg_maniskill.envs.spec import load_spec, task_names

TASKS = task_names()


def test_every_spec_names_a_registered_env():
    from mani_skill.utils.registration import REGISTERED_ENVS

    import atg_maniskill

    atg_maniskill.load_envs()
    assert len(TASKS) >= 4
    for task in TASKS:
        assert load_spec(task).env_id in REGISTERED_ENVS


@pytest.mark.parametrize("task", TASKS)
@pytest.mark.parametrize("obs_mode", ["state", "state_dict", "rgbd", "pointcloud"])
def test_obs_modes(make_env, task, obs_mode):
    env = make_env(load_spec(task).env_id, obs_mode=obs_mode)
    obs, info = env.reset(seed=0)
    obs, *_ = env.step(env.action_space.sample())
    if obs_mode == "state":
        assert obs.shape[0] == 1 and obs.ndim == 2
    elif obs_mode == "state_dict":
        extra = obs["extra"]
        assert extra["tcp_pose"].shape == (1, 7) and extra["gripper_opening"].shape == (1, 1)
        for name in load_spec(task).objects:
            assert extra[f"{name}_pose"].shape == (1, 7)
    elif obs_mode == "rgbd":
        cam = obs["sensor_data"]["global_camera"]
        assert cam["rgb"].shape == (1, 128, 128, 3) and cam["depth"].shape == (1, 128, 128, 1)  # ManiSkill's size
        assert cam["rgb"].float().std() > 5  # a real picture, not a blank frame
        assert not any(k.endswith("_pose") and k != "tcp_pose" for k in obs["extra"])  # as in ManiSkill's tasks
    else:
        assert obs["pointcloud"]["xyzw"].shape[-1] == 4


def test_the_paper_camera_is_the_d435is_640_by_480_view_and_an_unknown_camera_is_refused(make_env):
    env = make_env("ATG-ButtonPressing-v1", obs_mode="rgb", camera="paper")
    obs, _ = env.reset(seed=0)
    rgb = obs["sensor_data"]["global_camera"]["rgb"]
    assert rgb.shape == (1, 480, 640, 3) and rgb.float().std() > 5
    intrinsic = obs["sensor_param"]["global_camera"]["intrinsic_cv"][0]
    horizontal_fov = 2 * np.degrees(np.arctan(320 / float(intrinsic[0, 0])))
    assert abs(horizontal_fov - 69.0) < 0.1
    with pytest.raises(ValueError, match="unknown camera 'd455'; choose from maniskill, paper"):
        make_env("ATG-ButtonPressing-v1", camera="d455")


def test_object_poses_enter_visual_observations_only_when_asked_and_no_render_warning(make_env):
    import subprocess
    import sys

    spec = load_spec("mouse_placement")
    obs, _ = make_env(spec.env_id, obs_mode="rgb", object_poses_in_obs=True).reset(seed=0)
    assert {f"{n}_pose" for n in spec.objects} <= set(obs["extra"])
    out = subprocess.run(
        [
            sys.executable,
            "-c",
            f"import gymnasium as gym, atg_maniskill; gym.make('{spec.env_id}', obs_mode='rgb').reset(seed=0)",
        ],
        capture_output=True,
        text=True,
    )
    assert out.returncode == 0 and "sapien_cuda" not in out.stderr + out.stdout


def _object_poses(env):
    return {n: o.pose.raw_pose.numpy().copy() for n, o in env.unwrapped.objects.items()}


@pytest.mark.parametrize("task", TASKS)
def test_same_seed_gives_same_initial_poses(make_env, task):
    env = make_env(load_spec(task).env_id)
    env.reset(seed=5)
    first = _object_poses(env)
    env.reset(seed=6)
    other = _object_poses(env)
    env.reset(seed=5)
    again = _object_poses(env)
    for name in first:
        np.testing.assert_array_equal(first[name], again[name])
    assert any(not np.allclose(first[n], other[n]) for n in first)


def _assert_layouts_fit(spec, xy: dict[str, np.ndarray]) -> None:
    """Every env's layout (name -> (B, 2) positions) lies inside the spec's ranges, no two footprints
    overlapping."""
    for name, o in spec.objects.items():
        assert (np.abs(xy[name][:, 0] - o.xy[0]) <= o.xy_half_range[0] + 1e-6).all()
        assert (np.abs(xy[name][:, 1] - o.xy[1]) <= o.xy_half_range[1] + 1e-6).all()
    names = list(spec.objects)
    for i, a in enumerate(names):
        for b in names[i + 1 :]:
            gap = np.linalg.norm(xy[a] - xy[b], axis=1)
            assert (gap >= spec.objects[a].footprint + spec.objects[b].footprint - 1e-6).all()


@pytest.mark.parametrize("task", TASKS)
def test_layouts_stay_inside_the_spec_ranges_without_overlap(make_env, task):
    spec = load_spec(task)
    env = make_env(spec.env_id)
    for seed in range(10):
        env.reset(seed=seed)
        _assert_layouts_fit(spec, {name: pose[:, :2] for name, pose in _object_poses(env).items()})


@pytest.mark.parametrize("task", TASKS)
def test_thousands_of_layouts_all_fit_even_where_the_first_objects_box_one_in(make_env, task):
    """Sequential placement can leave a later object no room (storage box T2's eraser, about 1 in
    1000 layouts, e.g. torch seed 694): that env's layout is drawn afresh instead of raising."""
    import torch

    spec = load_spec(task)
    env = make_env(spec.env_id, obs_mode="none").unwrapped
    torch.manual_seed(694)
    layout = env._sample_layout(3000, {})
    _assert_layouts_fit(spec, {name: xyyaw[:, :2].numpy() for name, xyyaw in layout.items()})
    torch.manual_seed(694)
    _assert_layouts_fit(spec, {name: xyyaw[:, :2].numpy() for name, xyyaw in env._sample_layout(1, {}).items()})


def test_the_default_control_mode_is_a_delta_mode_as_in_maniskills_agents(make_env):
    assert make_env(load_spec("button_pressing").env_id).unwrapped.control_mode == "pd_joint_delta_pos"


CONTROL_MODES = ["pd_joint_delta_pos", "pd_joint_pos", "pd_ee_pose", "pd_ee_delta_pose"]


def _random_action_successes(env, episodes: int, steps: int) -> int:
    """Episodes of uniformly random actions in which ``success`` (or a goal subtask) ever held."""
    spec = load_spec(env.unwrapped.TASK)
    goal_flags = [f"subtask_{k}_{s.name}" for k, s in enumerate(spec.subtasks) if s.kind != "grasp"]
    env.action_space.seed(0)
    wins = 0
    for episode in range(episodes):
        env.reset(seed=episode)
        for _ in range(steps):
            *_, info = env.step(env.action_space.sample())
            if bool(info["success"][0]) or any(bool(info[k][0]) for k in goal_flags):
                wins += 1
                break
    return wins


@pytest.mark.parametrize("control_mode", CONTROL_MODES)
@pytest.mark.parametrize("task", TASKS)
def test_random_actions_rarely_succeed_in_any_control_mode(make_env, task, control_mode):
    """Success needs the task done as its docstring says: swinging the arm into the button (which
    "pressed" it in 3 of 20 episodes of absolute joint targets before the fingers had to touch the
    cap) does not count. The full check, 20 episodes of 120 steps, is the slow test below."""
    env = make_env(load_spec(task).env_id, control_mode=control_mode, obs_mode="none", reward_mode="none")
    assert _random_action_successes(env, episodes=10, steps=30) <= 1


@pytest.mark.slow
@pytest.mark.parametrize("control_mode", CONTROL_MODES)
@pytest.mark.parametrize("task", TASKS)
def test_random_actions_succeed_in_at_most_1_of_20_episodes(make_env, task, control_mode):
    env = make_env(load_spec(task).env_id, control_mode=control_mode, obs_mode="none", reward_mode="none")
    assert _random_action_successes(env, episodes=20, steps=120) <= 1


def test_an_arm_link_pressing_the_button_is_not_success(make_env):
    """With absolute joint targets the arm swings into the cap and depresses it (3 of these 20
    episodes, the forearm each time, measured before fingers were required): never success."""
    env = make_env(
        load_spec("button_pressing").env_id, control_mode="pd_joint_pos", obs_mode="none", reward_mode="none"
    )
    env.action_space.seed(0)
    pressed_by_arm = 0
    for episode in range(20):
        env.reset(seed=episode)
        for _ in range(120):
            *_, info = env.step(env.action_space.sample())
            if info["cap_depression"][0] >= 0.006 and not bool(info["cap_touched_by_finger"][0]):
                pressed_by_arm += 1
                assert not bool(info["success"][0]) and not bool(info["subtask_0_press"][0])
    assert pressed_by_arm > 0  # the arm did press the cap down


@pytest.mark.parametrize("task", TASKS)
def test_evaluate_reports_success_and_each_subtask_in_order(make_env, task):
    spec = load_spec(task)
    env = make_env(spec.env_id)
    env.reset(seed=0)
    info = env.unwrapped.evaluate()
    keys = [k for k in info if k.startswith("subtask_")]
    assert keys == [f"subtask_{k}_{s.name}" for k, s in enumerate(spec.subtasks)]
    assert info["success"].dtype.is_floating_point is False


@pytest.mark.parametrize("task", [t for t in TASKS if any(o.friction for o in load_spec(t).objects.values())])
def test_dynamics_randomization_changes_friction_and_mass(make_env, task):
    spec = load_spec(task)
    env = make_env(spec.env_id, randomize_dynamics=True)
    name = next(n for n, o in spec.objects.items() if o.friction)
    body = env.unwrapped.objects[name]._bodies[0]
    env.reset(seed=0)
    first = (body.mass, body.get_collision_shapes()[0].physical_material.static_friction)
    env.reset(seed=1)
    second = (body.mass, body.get_collision_shapes()[0].physical_material.static_friction)
    assert first != second
    lo, hi = spec.objects[name].friction
    assert lo <= second[1] <= hi
    env.reset(seed=0)
    assert (body.mass, body.get_collision_shapes()[0].physical_material.static_friction) == pytest.approx(first)
    env.reset(seed=2, options={"dynamics": {name: {"friction": 0.123, "mass_scale": 1.0}}})
    assert env.unwrapped.dynamics[name]["friction"] == 0.123


def test_the_gpu_per_env_dynamics_draw_sets_each_body_from_the_batched_rng(make_env):
    """The draw the GPU simulation makes while building the scene (``_draw_dynamics_per_env``), run
    on the CPU's one sub-scene: in range, set on the body, and repeated by the same episode seed."""
    spec = load_spec("mouse_placement")
    env = make_env(spec.env_id, randomize_dynamics=True)
    env.reset(seed=4)
    unwrapped = env.unwrapped
    unwrapped._draw_dynamics_per_env()
    drawn = unwrapped.dynamics["mouse"]
    body = unwrapped.objects["mouse"]._bodies[0]
    lo, hi = spec.objects["mouse"].friction
    assert len(drawn["friction"]) == 1 and lo <= drawn["friction"][0] <= hi
    assert body.get_collision_shapes()[0].physical_material.static_friction == pytest.approx(drawn["friction"][0])
    env.reset(seed=4)
    unwrapped._draw_dynamics_per_env()
    assert unwrapped.dynamics["mouse"] == drawn


@pytest.mark.parametrize("task", TASKS)
def test_the_cpu_contact_index_gives_maniskills_pairwise_forces(make_env, task):
    """``contact_force`` (indexed once per step, summed on demand) against ManiSkill's own pairwise
    query on the bodies ``evaluate`` asks about, while random actions knock things about."""
    from mani_skill.utils.structs import Actor

    env = make_env(load_spec(task).env_id)
    env.reset(seed=0)
    env.action_space.seed(0)
    u = env.unwrapped
    bodies = [u.agent.finger1_link, u.agent.finger2_link, u.table]
    for obj in u.objects.values():
        bodies += [obj] if isinstance(obj, Actor) else obj.links
    touching = 0
    for _ in range(15):
        env.step(env.action_space.sample())
        for a in bodies:
            for b in bodies:
                if a is b:
                    continue
                ours, theirs = u.contact_force(a, b), u.scene.get_pairwise_contact_forces(a, b)
                np.testing.assert_allclose(ours.numpy(), theirs.numpy(), rtol=1e-5, atol=1e-5)
                if not u.may_touch(a, b):
                    assert not ours.any()
                touching += bool(ours.any())
    loose = [o for o in u.objects.values() if isinstance(o, Actor) and o.px_body_type == "dynamic"]
    assert touching > 0 or not loose  # loose objects stand on the table (the button is fixed to it)
