"""Runs commands of lerobot and of the plugin one after another in one fresh interpreter, each entry point
called as its console script calls it (the command's module imported first, the plugin loaded by the entry
point), so that a test pays lerobot's import once; returns each command's exit code and output."""

import json
import os
import subprocess
import sys
from pathlib import Path

HOOKS = Path(__file__).resolve().parents[1] / "scripts" / "offline_tiny"
ENV = {**os.environ, "MUJOCO_GL": "egl", "HF_HUB_OFFLINE": "1", "OMP_NUM_THREADS": "1",
       # the test-only tiny-model hooks (scripts/offline_tiny) ahead of the caller's path, which may hold a worktree
       "PYTHONPATH": os.pathsep.join(filter(None, [str(HOOKS), os.environ.get("PYTHONPATH")]))}

DRIVER = """
import contextlib, importlib, io, json, socket, sys, time

# each command's module first, as its console script imports it
import lerobot.scripts.lerobot_eval, lerobot.scripts.lerobot_rollout, lerobot.scripts.lerobot_train

def wait_for(port):
    deadline = time.monotonic() + 300
    while time.monotonic() < deadline:
        with socket.socket() as probe:
            if probe.connect_ex(("127.0.0.1", port)) == 0:
                return
        time.sleep(0.5)
    raise TimeoutError(f"nothing listens on 127.0.0.1:{port}")

def run(entry, argv):
    module, name = entry.split(":")
    sys.argv = argv
    output = io.StringIO()
    with contextlib.redirect_stdout(output), contextlib.redirect_stderr(output):
        try:
            getattr(importlib.import_module(module), name)()
            code = 0
        except SystemExit as stop:
            code = stop.code
    return {"code": code, "output": output.getvalue()}

results = {}
for name, entry, argv, port in json.loads(sys.argv[1]):
    if port is not None:
        wait_for(port)
    results[name] = run(entry, argv)
print(json.dumps(results))
"""


def run_commands(commands: list[tuple], cwd: Path, timeout: int = 600) -> dict[str, dict]:
    """``{name: {"code", "output"}}`` of ``commands``: ``(name, "module:function", argv)``, or with a fourth
    item, a port on 127.0.0.1 that must accept connections before the command runs."""
    padded = [(*command, None) if len(command) == 3 else command for command in commands]
    done = subprocess.run([sys.executable, "-c", DRIVER, json.dumps(padded)], env=ENV, cwd=cwd,
                          capture_output=True, text=True, timeout=timeout)
    assert done.returncode == 0, done.stderr[-4000:]
    return json.loads(done.stdout.strip().splitlines()[-1])


def last_line(output: str) -> str:
    return [line for line in output.splitlines() if line.strip()][-1]


def assert_ends_with(output: str, *words: str) -> None:
    line = last_line(output)
    assert line.startswith("error: ") and all(word in line for word in words), output[-3000:]
    assert "Traceback" not in output, output[-3000:]
