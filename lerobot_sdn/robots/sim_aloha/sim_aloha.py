"""The simulated ALOHA robot: gym-aloha's MuJoCo scene and task, stepped by lerobot's control loop.

Each ``send_action`` advances the simulation by one gym-aloha control period (``DT`` = 1/50 s), whatever the
caller's loop rate, so run the loop at ``--fps=50`` for real-time behaviour. The scene is laid out once, at
``connect``: nothing resets the objects between episodes, as on a real bench without an operator.
"""

from __future__ import annotations

import atexit
import queue
import threading
from collections.abc import Callable
from concurrent.futures import Future
from typing import Any

import numpy as np
from dm_control import mujoco
from dm_control.rl.control import compute_n_steps
from gym_aloha.constants import ASSETS_DIR, DT, JOINTS
from gym_aloha.tasks import sim
from gym_aloha.utils import sample_box_pose, sample_insertion_pose
from lerobot.robots.robot import Robot
from lerobot.utils.errors import DeviceAlreadyConnectedError, DeviceNotConnectedError

from lerobot_sdn.envs.aloha_fast import load_physics_without_shadows
from lerobot_sdn.robots.sim_aloha.config_sim_aloha import ROBOT_TYPE, SimAlohaConfig

_SCENES = {
    "insertion": ("bimanual_viperx_insertion.xml", sim.InsertionTask,
                  lambda seed: np.concatenate(sample_insertion_pose(seed))),
    "transfer_cube": ("bimanual_viperx_transfer_cube.xml", sim.TransferCubeTask, sample_box_pose),
}
"""gym-aloha's scene file, task class and object-pose sampler per task, as its ``AlohaEnv`` pairs them."""

JOINT_KEYS = tuple(f"{joint}.pos" for joint in JOINTS)
"""Observation and action keys, in gym-aloha's joint order: per arm six joint angles (rad), then the gripper
opening normalised to [0, 1] (0 closed, 1 open)."""


class _GLThread:
    """The one thread that makes every GL call on a physics' render context.

    An EGL context is current on one thread only, and lerobot's callers differ: the async robot client renders
    in its control-loop thread and disconnects from the main one. The thread also holds the physics, so a robot
    dropped without ``disconnect`` (lerobot's ``Robot.__del__`` disconnects it) still frees it here.

    The thread is a daemon, so it never keeps a process alive; and because a daemon thread stops running when
    the interpreter finalises (where ``Robot.__del__`` would wait for it forever), a process that ends
    without ``disconnect`` (a command failing after ``connect``) frees the physics at exit, while the thread
    still runs.
    """

    def __init__(self, physics: Any, name: str) -> None:
        self._calls: queue.SimpleQueue = queue.SimpleQueue()
        self._thread = threading.Thread(target=self._serve, args=(physics,), name=name, daemon=True)
        self._thread.start()
        # Making a render context registers dm_control's exit handler, which would free the context from the
        # main thread (an EGL error). Made here, before close is registered, that handler runs after close
        # (exit handlers run last-registered first), and close frees the context on this thread.
        self.run(lambda physics: physics.contexts)
        atexit.register(self.close)

    def _serve(self, physics: Any) -> None:
        while (call := self._calls.get()) is not None:
            function, result = call
            try:
                result.set_result(function(physics))
            except BaseException as error:  # handed to the caller, who raises it
                result.set_exception(error)

    def run(self, function: Callable[[Any], Any]) -> Any:
        """``function(physics)`` on the GL thread; blocks until it returns."""
        result: Future = Future()
        self._calls.put((function, result))
        return result.result()

    def close(self) -> None:
        """Free the physics' contexts and end the thread (once)."""
        atexit.unregister(self.close)
        if not self._thread.is_alive():
            return
        self.run(lambda physics: physics.free())
        self._calls.put(None)
        self._thread.join()


class SimAloha(Robot):
    """gym-aloha's bimanual ViperX scene as a lerobot ``Robot``: joint positions and camera images in, joint
    position targets out. A test bench for dry runs of the real-robot path; it drives no hardware."""

    config_class = SimAlohaConfig
    name = ROBOT_TYPE

    def __init__(self, config: SimAlohaConfig) -> None:
        super().__init__(config)
        self.config = config
        self._physics: Any = None
        self._task: Any = None
        self._substeps = 0
        self._gl: _GLThread | None = None

    @property
    def observation_features(self) -> dict[str, type | tuple[int, int, int]]:
        cameras = {name: (self.config.height, self.config.width, 3) for name in self.config.camera_names}
        return {**dict.fromkeys(JOINT_KEYS, float), **cameras}

    @property
    def action_features(self) -> dict[str, type]:
        return dict.fromkeys(JOINT_KEYS, float)

    @property
    def is_connected(self) -> bool:
        return self._physics is not None

    @property
    def is_calibrated(self) -> bool:
        return True  # joint positions come straight from the simulator

    def calibrate(self) -> None:
        """Nothing to calibrate in simulation."""

    def configure(self) -> None:
        """Nothing to configure in simulation."""

    def connect(self, calibrate: bool = True) -> None:
        """Load the scene and lay out its objects from ``config.seed``."""
        if self.is_connected:
            raise DeviceAlreadyConnectedError(f"{self} is already connected")
        scene, task_class, sample_pose = _SCENES[self.config.task]
        if self.config.stock_rendering:
            physics = mujoco.Physics.from_xml_path(str(ASSETS_DIR / scene))
        else:
            physics = load_physics_without_shadows(scene)
            # Like the shadow map, read when the first render makes the context; costs about half a render.
            physics.model.vis.quality.offsamples = 0
        task = task_class(random=self.config.seed)
        sim.BOX_POSE[0] = sample_pose(self.config.seed)  # gym-aloha's tasks read the object pose from here
        with physics.reset_context():
            task.initialize_episode(physics)
        self._physics, self._task = physics, task
        self._gl = _GLThread(physics, name=f"{self.name}-gl")
        self._substeps = compute_n_steps(DT, physics.timestep())

    def get_observation(self) -> dict[str, Any]:
        """Joint positions (``<joint>.pos``) and one ``(H, W, 3)`` uint8 image per configured camera."""
        physics = self._connected_physics()
        joints = dict(zip(JOINT_KEYS, map(float, self._task.get_qpos(physics)), strict=True))
        # MuJoCo's renders come back as a flipped view (negative strides), which torch.from_numpy refuses
        images = {name: np.ascontiguousarray(self._gl.run(self._renderer(name))) for name in self.config.camera_names}
        return {**joints, **images}

    def send_action(self, action: dict[str, Any]) -> dict[str, float]:
        """Apply the 14 joint targets and advance the simulation by one control period; returns what was sent."""
        physics = self._connected_physics()
        missing = [key for key in JOINT_KEYS if key not in action]
        unknown = [key for key in action if key not in JOINT_KEYS]
        if missing or unknown:
            raise ValueError(f"{self.name} takes exactly the joint targets {list(JOINT_KEYS)}: "
                             f"missing {missing}, unknown {unknown}")
        # float32, as gym-aloha's action space: its gripper conversion then rounds exactly as in its env
        targets = np.array([action[key] for key in JOINT_KEYS], dtype=np.float32)
        self._task.before_step(targets, physics)
        physics.step(self._substeps)
        self._task.after_step(physics)
        return dict(zip(JOINT_KEYS, map(float, targets), strict=True))

    def disconnect(self) -> None:
        """Release the simulation and its render contexts."""
        self._connected_physics()
        self._gl.close()
        self._physics = self._task = self._gl = None

    def _renderer(self, camera: str) -> Callable[[Any], np.ndarray]:
        height, width = self.config.height, self.config.width
        return lambda physics: physics.render(height=height, width=width, camera_id=camera)

    def _connected_physics(self) -> Any:
        if self._physics is None:
            raise DeviceNotConnectedError(f"{self} is not connected")
        return self._physics
