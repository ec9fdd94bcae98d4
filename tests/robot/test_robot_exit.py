"""A command that fails after connecting the simulated robot exits at once. The robot, held by the failing
frame, used to be disconnected by lerobot's ``Robot.__del__`` only during interpreter finalisation, where it
waited forever for its (daemon) render thread, which no longer runs then."""

import os
import subprocess
import sys

FAILING_COMMAND = """
import sys
from pathlib import Path
from lerobot.robots import make_robot_from_config
import lerobot_sdn  # noqa: F401
from lerobot_sdn.robots import SimAlohaConfig


def build_context():  # as lerobot-rollout's build_rollout_context: connect, then fail on something else
    robot = make_robot_from_config(SimAlohaConfig(calibration_dir=Path(sys.argv[1]), height=24, width=32))
    robot.connect()
    robot.get_observation()
    raise ValueError("the command failed after connecting the robot")


build_context()
"""


def test_a_failure_after_connect_ends_the_process(tmp_path):
    env = {**os.environ, "MUJOCO_GL": "egl", "OMP_NUM_THREADS": "1"}
    done = subprocess.run([sys.executable, "-c", FAILING_COMMAND, str(tmp_path)], capture_output=True,
                          text=True, timeout=120, env=env)
    lines = [line for line in done.stderr.splitlines() if line.strip()]
    assert done.returncode == 1, done.stderr[-3000:]
    assert lines[-1] == "ValueError: the command failed after connecting the robot", done.stderr[-3000:]
    assert "EGLError" not in done.stderr  # the render context was freed on its own thread, not at exit
