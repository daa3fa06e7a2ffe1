"""The wheel carries everything: installed into a fresh venv, a script elsewhere creates the envs."""

import os
import subprocess
import sys
import sysconfig
import textwrap
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]

SCRIPT = textwrap.dedent(
    """
    import gymnasium as gym
    import atg_maniskill
    assert "{venv}" in atg_maniskill.__file__, atg_maniskill.__file__
    for obs_mode in ("state", "state_dict", "rgbd", "pointcloud"):
        env = gym.make("ATG-CupHanging-v1", obs_mode=obs_mode)
        env.reset(seed=0)
        env.step(env.action_space.sample())
        robot = (env.unwrapped.agent.uid, env.unwrapped.agent.urdf_path)
        env.close()
    print("robot", *robot)
    from atg_maniskill.harness.table1 import REFERENCE
    assert "{venv}" in str(REFERENCE) and REFERENCE.is_file(), REFERENCE
    """
)


def test_wheel_installs_and_creates_an_env_outside_the_repo(tmp_path):
    subprocess.run(
        [
            sys.executable,
            "-m",
            "pip",
            "wheel",
            str(REPO),
            "--no-deps",
            "--no-build-isolation",
            "-q",
            "-w",
            str(tmp_path / "dist"),
        ],
        check=True,
        capture_output=True,
    )
    wheel = next((tmp_path / "dist").glob("atg_maniskill-*.whl"))
    venv = tmp_path / "venv"
    subprocess.run([sys.executable, "-m", "venv", "--without-pip", str(venv)], check=True)
    site = next(venv.glob("lib/python*/site-packages"))
    # The fresh venv sees the dependencies (not our editable install: .pth files of an added
    # directory are not processed), and gets the package itself only from the wheel.
    (site / "deps.pth").write_text(sysconfig.get_paths()["purelib"] + "\n")
    subprocess.run(
        [sys.executable, "-m", "pip", "install", "--no-deps", "-q", "--target", str(site), str(wheel)],
        check=True,
        capture_output=True,
    )
    workdir = tmp_path / "elsewhere"
    workdir.mkdir()
    (workdir / "use_env.py").write_text(SCRIPT.format(venv=venv))
    outside = {k: v for k, v in os.environ.items() if k != "PYTHONPATH"}  # a checkout on it would shadow the wheel
    out = subprocess.run(
        [str(venv / "bin" / "python"), "use_env.py"], cwd=workdir, capture_output=True, text=True, env=outside
    )
    assert out.returncode == 0, out.stderr[-2000:]
    assert f"robot ur10_robotiq {venv}" in out.stdout


def test_the_venv_has_the_versions_constraints_txt_pins():
    """``make install`` installs with ``-c constraints.txt``: a machine that simulates with other releases
    would make records that other machines cannot rebuild (docs/reproducing.md)."""
    from importlib import metadata

    from atg_maniskill.harness.ledger import ENVIRONMENT_PACKAGES

    pins = {}
    for line in (REPO / "constraints.txt").read_text().splitlines():
        if line.strip() and not line.startswith("#"):
            name, _, version = line.partition("==")
            pins[name.lower().replace("_", "-")] = version
    assert {p.replace("_", "-") for p in ENVIRONMENT_PACKAGES} <= set(pins)
    installed = {name: metadata.version(name) for name in pins}
    assert {n: v for n, v in installed.items() if v != pins[n]} == {}
