"""``import lerobot_sdn`` (what every lerobot CLI does) loads no simulator and no detector, and still
registers the plugin's env and robot types. A fresh interpreter measures it."""

import json
import os
import subprocess
import sys

HEAVY = ("mujoco", "dm_control", "gym_aloha", "OpenGL", "transformers.models.grounding_dino",
         "transformers.models.sam2", "transformers.models.sam2_video", "lerobot.scripts.lerobot_eval")
"""What the plugin must not import: the simulator stack, the detector and tracker models, lerobot-eval."""

PROBE = f"""
import json, sys, time
start = time.perf_counter()
import lerobot.policies, lerobot.envs.configs, lerobot.robots.config  # lerobot's own share, imported first
lerobot_seconds = time.perf_counter() - start
import lerobot_sdn
total = time.perf_counter() - start
from lerobot.envs.configs import EnvConfig
from lerobot.robots.config import RobotConfig
print(json.dumps({{"lerobot_s": lerobot_seconds, "plugin_s": total - lerobot_seconds,
                  "loaded": [m for m in {HEAVY!r} if m in sys.modules],
                  "envs": sorted(EnvConfig.get_known_choices()),
                  "robots": sorted(RobotConfig.get_known_choices())}}))
"""


def test_the_plugin_imports_no_simulator_and_no_detector(record_property):
    done = subprocess.run([sys.executable, "-c", PROBE], capture_output=True, text=True, timeout=300,
                          env={**os.environ, "OMP_NUM_THREADS": "1", "HF_HUB_OFFLINE": "1"})
    assert done.returncode == 0, done.stderr[-3000:]
    probe = json.loads(done.stdout.strip().splitlines()[-1])
    assert probe["loaded"] == []
    assert {"aloha_fast", "aloha_sdn", "aloha_fast_sdn", "aloha"} <= set(probe["envs"])
    assert "sim_aloha" in probe["robots"]
    record_property("lerobot_import_s", round(probe["lerobot_s"], 2))
    record_property("plugin_import_s", round(probe["plugin_s"], 2))
    print(f"import: lerobot {probe['lerobot_s']:.2f} s, then lerobot_sdn {probe['plugin_s']:.2f} s")
