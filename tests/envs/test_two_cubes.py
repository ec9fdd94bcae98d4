"""Two-cube TransferCube (``AlohaTransferCubeDistractor-v0`` / ``...Instruction-v0``): the scene against
gym-aloha's TransferCube, the success and ``wrong_object`` rule on hand-set states, the first-lifted cube, the
poses, the instruction, the scripted expert handing over either cube, and recording wrong-object
demonstrations."""

import mujoco
import numpy as np
import pytest
from gym_aloha.constants import ASSETS_DIR
from gym_aloha.tasks.sim import BOX_POSE, TransferCubeTask
from gym_aloha.utils import sample_box_pose

from lerobot_sdn.envs import two_cubes
from lerobot_sdn.envs.aloha_fast import make_joint_env
from lerobot_sdn.envs.configs import AlohaFastEnv
from lerobot_sdn.envs.scripted_expert import expert_succeeds, joint_trajectory, planned_poses
from lerobot_sdn.envs.two_cube_env import TwoCubeAlohaEnv
from lerobot_sdn.envs.two_cubes import (
    BLUE_REGION,
    CUBE_QPOS,
    RED_REGION,
    TwoCubeTransferTask,
    blue_pose,
    cube_poses,
    instructed_cube,
    transfer_stage,
    two_cube_model,
)

LEFT = "vx300s_left/10_left_gripper_finger"
RIGHT = "vx300s_right/10_right_gripper_finger"


@pytest.mark.parametrize(
    ("contacts", "stage"),
    [
        ([], 0),
        ([("red_box", "table")], 0),
        ([(RIGHT, "red_box"), ("red_box", "table")], 1),
        ([("red_box", RIGHT)], 2),
        ([("red_box", RIGHT), (LEFT, "red_box"), ("table", "red_box")], 3),
        ([("red_box", LEFT), ("red_box", RIGHT)], 4),
        ([("blue_box", LEFT), ("red_box", "table")], 0),  # another cube's contacts do not count
    ],
)
def test_transfer_stage_is_gym_alohas_rule_for_the_named_cube(contacts, stage):
    assert transfer_stage(contacts, "red_box") == stage
    renamed = [tuple(name.replace("red_box", "cube_x") for name in pair) for pair in contacts]
    assert transfer_stage(renamed, "cube_x") == stage


def _handover_state(seed: int) -> np.ndarray:
    """qpos of the two-cube scene at the first step where the expert's red cube is handed over."""
    env = make_joint_env("transfer_cube_distractor", 1, 1, cameras=())
    BOX_POSE[0] = cube_poses(seed)
    env.reset()
    for action in joint_trajectory("transfer_cube_distractor", seed):
        if env.step(action).reward == 4:
            return env.physics.data.qpos.copy()
    raise AssertionError("the expert never handed the red cube over")


def _judge(task_name: str, target: str, qpos: np.ndarray) -> tuple[int, bool, int]:
    """(reward, wrong_object, gym-aloha's own TransferCube reward of the red cube) of a hand-set state."""
    env = make_joint_env(task_name, 1, 1, cameras=())
    env.task.target = target
    with env.physics.reset_context():
        env.physics.data.qpos[:] = qpos
    reward = env.task.get_reward(env.physics)
    return reward, env.task.wrong_object, TransferCubeTask.get_reward(env.task, env.physics)


def test_success_and_wrong_object_from_hand_set_states():
    held = _handover_state(seed=4)
    resting_blue = held[CUBE_QPOS["blue"]].copy()
    swapped = held.copy()  # the blue cube where the left gripper holds the red one, the red one on the table
    swapped[CUBE_QPOS["blue"]], swapped[CUBE_QPOS["red"]] = held[CUBE_QPOS["red"]], resting_blue
    # target handed over: success; gym-aloha's own rule on the same state agrees
    assert _judge("transfer_cube_distractor", "red", held) == (4, False, 4)
    # the other cube handed over: no reward for the target, wrong_object (gym-aloha's red cube rule: 0 too)
    assert _judge("transfer_cube_distractor", "red", swapped) == (0, True, 0)
    # the instruction task with the blue cube named: the same two states with the verdicts exchanged
    assert _judge("transfer_cube_instruction", "blue", swapped)[:2] == (4, False)
    assert _judge("transfer_cube_instruction", "blue", held)[:2] == (0, True)


def _first_lift_flags(monkeypatch, target: str, steps: list[list[tuple[str, str]]]) -> list[tuple[bool, bool]]:
    """(target_lifted_first, other_lifted_first) after each reward of a task whose contacts are ``steps``."""
    task = TwoCubeTransferTask()
    task.target = target
    flags = []
    for contacts in steps:
        monkeypatch.setattr(two_cubes, "contact_pairs", lambda physics, contacts=contacts: contacts)
        task.get_reward(physics=None)
        flags.append((task.target_lifted_first, task.other_lifted_first))
    return flags


def test_the_first_cube_lifted_is_remembered_and_a_tie_names_neither(monkeypatch):
    touched, red_up, blue_up = [(RIGHT, "red_box"), ("red_box", "table")], [("red_box", RIGHT)], [("blue_box", LEFT)]
    # touching on the table is no lift; the red cube lifted first stays first after it drops and blue is lifted
    assert _first_lift_flags(monkeypatch, "red", [touched, red_up, [], blue_up]) == [
        (False, False), (True, False), (True, False), (True, False)]
    assert _first_lift_flags(monkeypatch, "blue", [touched, red_up, blue_up]) == [
        (False, False), (False, True), (False, True)]
    # both lifted at the same step: neither was chosen, and nothing later changes that
    assert _first_lift_flags(monkeypatch, "red", [red_up + blue_up, red_up]) == [(False, False), (False, False)]


@pytest.mark.parametrize("go_for", ["target", "other"])
def test_env_reports_the_cube_the_expert_lifted_first(go_for):
    seed = 1  # instructed_cube(1) is blue
    env = TwoCubeAlohaEnv("transfer_cube_instruction", obs_type="pixels_agent_pos", observation_height=24,
                          observation_width=32)
    _, info = env.reset(seed=seed)
    assert (info["target_lifted_first"], info["other_lifted_first"]) == (False, False)
    cube = "blue" if go_for == "target" else "red"
    actions = joint_trajectory("transfer_cube_instruction", seed,
                               plan_poses=planned_poses("transfer_cube_instruction", seed, cube))
    seen = []
    for action in actions:
        _, _, terminated, _, info = env.step(action)
        seen.append((info["target_lifted_first"], info["other_lifted_first"]))
        if terminated:
            break
    assert terminated and seen[0] == (False, False)
    assert seen[-1] == ((True, False) if go_for == "target" else (False, True))
    assert (info["is_success"], info["wrong_object"]) == ((True, False) if go_for == "target" else (False, True))


def test_two_cube_model_is_transfer_cube_plus_a_copy_of_its_cube():
    """Every array of gym-aloha's TransferCube model is the two-cube model's (on the elements they share) bit
    for bit, and the blue cube's parameters are the red cube's, but for bookkeeping (ids, addresses), pose and
    colour."""
    old = mujoco.MjModel.from_xml_path(str(ASSETS_DIR / "bimanual_viperx_transfer_cube.xml"))
    new = two_cube_model()
    counts = {"body_": old.nbody, "geom_": old.ngeom, "jnt_": old.njnt, "dof_": old.nv, "actuator_": old.nu,
              "mesh_": old.nmesh, "eq_": old.neq}
    # world's subtree mass gains the cube; the last run of simple dofs and the mesh BVH addresses move on
    bookkeeping = {"body_subtreemass", "dof_simplenum", "mesh_bvhadr"}
    compared, differing = 0, []
    for name in dir(old):
        prefix = next((p for p in counts if name.startswith(p)), None)
        value = getattr(old, name)
        if prefix and isinstance(value, np.ndarray) and value.shape[:1] == (counts[prefix],):
            compared += 1
            if not np.array_equal(value, getattr(new, name)[: counts[prefix]]):
                differing.append(name)
    assert compared > 100 and set(differing) == bookkeeping
    np.testing.assert_array_equal(new.body_subtreemass[1:old.nbody], old.body_subtreemass[1:])
    assert new.body_subtreemass[0] == pytest.approx(old.body_subtreemass[0] + old.body("box").mass[0])
    assert all(getattr(old.opt, f) == pytest.approx(getattr(new.opt, f)) for f in ("timestep", "impratio"))
    assert (old.opt.integrator, old.opt.solver, old.opt.iterations) == (
        new.opt.integrator, new.opt.solver, new.opt.iterations)

    def differing_fields(prefix: str, red: int, blue: int) -> set[str]:
        return {name for name in dir(new) if name.startswith(prefix)
                and isinstance(getattr(new, name), np.ndarray) and getattr(new, name).ndim
                and not np.array_equal(getattr(new, name)[red], getattr(new, name)[blue])}

    ids = {"bodyid", "rootid", "treeid", "weldid", "dofadr", "geomadr", "jntadr", "bvhadr", "qposadr"}
    pairs = [("body_", "box", "blue_box", {"pos"}), ("geom_", "red_box", "blue_box", {"rgba"}),
             ("jnt_", "red_box_joint", "blue_box_joint", set())]
    for prefix, red, blue, own in pairs:
        kind = {"body_": mujoco.mjtObj.mjOBJ_BODY, "geom_": mujoco.mjtObj.mjOBJ_GEOM,
                "jnt_": mujoco.mjtObj.mjOBJ_JOINT}[prefix]
        red_id, blue_id = (mujoco.mj_name2id(new, kind, name) for name in (red, blue))
        fields = {name.removeprefix(prefix) for name in differing_fields(prefix, red_id, blue_id)}
        assert fields <= ids | own, fields


def test_parked_distractor_leaves_transfer_cube_physics_equal_up_to_rounding():
    """Same seed and expert actions on TransferCube and on the two-cube scene with the blue cube parked on a
    far corner of the table: equal to rounding (MuJoCo's sums now run over 28 dofs, not 22) until the gripper
    touches the cube, which amplifies rounding (TransferCube against itself with its cube moved by 1e-16 m
    parts the same way), and both hand the cube over."""
    seed = 3
    actions = joint_trajectory("transfer_cube", seed)
    one = make_joint_env("transfer_cube", 1, 1, cameras=())
    two = make_joint_env("transfer_cube_distractor", 1, 1, cameras=())
    poses = cube_poses(seed)
    poses[7:10] = [-0.5, 0.95, 0.02]
    BOX_POSE[0] = poses
    two.reset()
    BOX_POSE[0] = poses[:7]
    one.reset()
    deviations, rewards = [], []
    for action in actions:
        rewards.append((one.step(action).reward, two.step(action).reward))
        a, b = one.physics.data, two.physics.data
        reference = np.concatenate([a.qpos, a.qvel, a.ctrl])
        deviations.append(np.abs(reference - np.concatenate([b.qpos[:23], b.qvel[:22], b.ctrl])).max())
    touched = next(step for step, (reward, _) in enumerate(rewards) if reward > 0)
    assert touched > 100 and max(deviations[:touched]) < 1e-15
    assert max(r for r, _ in rewards) == 4 and max(r for _, r in rewards) == 4
    np.testing.assert_allclose(two.physics.data.qpos[23:26], [-0.5, 0.95, 0.02], atol=1e-3)  # never moved


def test_cube_poses_are_independent_and_never_overlap():
    seeds = range(2000)
    red = np.array([cube_poses(seed)[:2] for seed in seeds])
    blue = np.array([cube_poses(seed)[7:9] for seed in seeds])
    for xy, ((x_low, x_high), (y_low, y_high)) in ((red, RED_REGION), (blue, BLUE_REGION)):
        assert (xy[:, 0] >= x_low).all() and (xy[:, 0] <= x_high).all()
        assert (xy[:, 1] >= y_low).all() and (xy[:, 1] <= y_high).all()
    # 4 cm cubes: centres at least 10 cm apart in y never overlap
    assert (blue[:, 1] - red[:, 1]).min() >= 0.1
    # |r| of 2000 independent samples has a standard error of ~0.022: every pairing stays near zero
    correlations = np.corrcoef(np.concatenate([red, blue], axis=1).T)[:2, 2:]
    assert np.abs(correlations).max() < 0.07, correlations
    quartiles = np.quantile(blue, [0.25, 0.75], axis=0)
    np.testing.assert_allclose(quartiles, [[0.05, 0.7375], [0.15, 0.8125]], atol=0.01)
    np.testing.assert_array_equal(cube_poses(5)[:7], sample_box_pose(5))
    assert (blue_pose(5) == blue_pose(5)).all() and not (blue_pose(5) == blue_pose(6)).all()
    named_blue = np.array([instructed_cube(seed) == "blue" for seed in seeds])
    assert 0.46 < named_blue.mean() < 0.54
    assert np.abs(np.corrcoef(np.concatenate([named_blue[:, None], red, blue], axis=1).T)[0, 1:]).max() < 0.07


def test_env_names_the_target_and_refuses_an_instruction_without_it():
    env = TwoCubeAlohaEnv("transfer_cube_instruction", obs_type="pixels_agent_pos", observation_height=24,
                          observation_width=32)
    for seed in range(6):
        env.reset(seed=seed)
        cube = instructed_cube(seed)
        assert env.task_description == f"transfer the {cube} cube" and env.target == cube
        assert env.object_roles == (("target", "distractor") if cube == "red" else ("distractor", "target"))
        np.testing.assert_array_equal(env._env.physics.data.qpos[16:30], cube_poses(seed))  # noqa: SLF001
    assert {instructed_cube(seed) for seed in range(6)} == {"red", "blue"}
    distractor = TwoCubeAlohaEnv("transfer_cube_distractor", obs_type="pixels_agent_pos",
                                 observation_height=24, observation_width=32)
    distractor.reset(seed=1)  # instructed_cube(1) is blue, but this task's target is always red
    assert instructed_cube(1) == "blue" and distractor.task_description == "transfer the red cube"
    assert distractor.object_roles == ("target", "distractor")
    with pytest.raises(ValueError, match=r"env.task_description: .* needs '\{cube\}'"):
        AlohaFastEnv(task="AlohaTransferCubeInstruction-v0", task_description="transfer the cube")
    custom = AlohaFastEnv(task="AlohaTransferCubeInstruction-v0", task_description="hand over the {cube} one")
    assert custom.gym_id == "lerobot_sdn_aloha_fast/AlohaTransferCubeInstruction-v0"


@pytest.mark.parametrize(
    ("task", "seed", "cube"),
    [("transfer_cube_distractor", 0, None), ("transfer_cube_distractor", 0, "blue"),
     ("transfer_cube_instruction", 1, None), ("transfer_cube_instruction", 1, "red")],
)
def test_expert_hands_over_either_cube(task, seed, cube):
    assert expert_succeeds(task, seed, cube)


def _black_render(physics, height, width, **_):
    return np.zeros((height, width, 3), np.uint8)


def test_recording_spreads_wrong_object_demos_and_names_each_episodes_cube(tmp_path, monkeypatch):
    from dm_control.mujoco import Physics
    from lerobot.datasets.lerobot_dataset import LeRobotDataset
    from record_expert_dataset import ACTION_KEY, record_expert_dataset  # scripts/ (tests/conftest.py)

    from lerobot_sdn.envs.scripted_expert import planned_poses

    # the recorded images play no part here, and rendering would take most of the test's time
    monkeypatch.setattr(Physics, "render", _black_render)
    summary = record_expert_dataset(tmp_path / "demos", episodes=2, height=24, width=32, first_seed=0,
                                    gym_task="AlohaTransferCubeInstruction-v0", distractor_share=0.5)
    assert summary.seeds == [0, 1] and summary.wrong_object_seeds == [1] and not summary.skipped_seeds
    dataset = LeRobotDataset("local/aloha_scripted", root=tmp_path / "demos")
    frames = dataset.hf_dataset.with_format(None)
    tasks = [dataset.meta.tasks.index[i] for i in frames["task_index"]]
    # seed 0 names the red cube and hands it over; seed 1 names the blue one and hands over the red one
    assert tasks[0] == tasks[399] == "transfer the red cube"
    assert tasks[400] == tasks[-1] == "transfer the blue cube"
    wrong = joint_trajectory("transfer_cube_instruction", 1, plan_poses=planned_poses(
        "transfer_cube_instruction", 1, "red")).astype(np.float32)
    np.testing.assert_array_equal(np.array(frames[ACTION_KEY][400:]), wrong)
    with pytest.raises(ValueError, match="two-cube tasks only"):
        record_expert_dataset(tmp_path / "other", episodes=1, gym_task="AlohaTransferCube-v0",
                              distractor_share=0.3)


def test_recording_the_instruction_task_names_each_cube_in_half_of_the_episodes(tmp_path, monkeypatch):
    from dm_control.mujoco import Physics
    from record_expert_dataset import instruction_quota, record_expert_dataset  # scripts/ (tests/conftest.py)

    assert instruction_quota("transfer_cube_instruction", 400) == {"red": 200, "blue": 200}
    assert instruction_quota("transfer_cube_instruction", 5) == {"red": 3, "blue": 2}
    assert instruction_quota("transfer_cube_distractor", 4) is None
    monkeypatch.setattr(Physics, "render", _black_render)
    # seeds 5, 6 and 7 name blue, blue, red: with 2 episodes, seed 6 would make blue's second
    assert [instructed_cube(seed) for seed in (5, 6, 7)] == ["blue", "blue", "red"]
    summary = record_expert_dataset(tmp_path / "demos", episodes=2, height=24, width=32, first_seed=5,
                                    gym_task="AlohaTransferCubeInstruction-v0")
    assert (summary.seeds, summary.passed_over_seeds, summary.skipped_seeds) == ([5, 7], [6], [])
