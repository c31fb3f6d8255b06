"""The wheel, installed by deploy/install.sh into a temporary prefix, run outside the checkout.

The install is marked ``package`` (minutes: a fresh venv with Pinocchio and PyBullet): not
part of ``make test``; ``make package-test`` and ``.ci/run`` run it. The base install (+ ``hw``, as
install.sh puts on the robot) runs the controller and ``analyze dof``; the ``sim`` extra,
added to the same venv, runs the sim; the three meet at the default endpoint (this test's
free port, ``$ROLLERCTL_ENDPOINT``) and turn the ball.
"""

from __future__ import annotations

import math
import os
import subprocess
import sys
import tomllib
import zipfile
from pathlib import Path

import pytest

from rollerctl.messages import ObjectState
from rollerctl.transport import Keys, make_config, open_session, subscribe_latest, wait_alive

ROOT = Path(__file__).resolve().parents[1]


def test_every_package_is_in_the_wheel_list() -> None:
    """pyproject.toml lists each folder with an __init__.py (a missing one: not installed)."""
    setuptools = tomllib.loads((ROOT / "pyproject.toml").read_text())["tool"]["setuptools"]
    renamed = {folder: name for name, folder in setuptools["package-dir"].items()}
    found = set()
    for init in ROOT.glob("*/**/__init__.py"):
        folder = init.parent.relative_to(ROOT).as_posix()
        if folder.split("/")[0] in ("tests", "build", ".venv"):
            continue
        top, _, rest = folder.partition("/")
        base = renamed.get(top, top)
        found.add(".".join([base, *rest.split("/")]) if rest else base)
    assert found == set(setuptools["packages"])


def _run(argv: list, cwd: Path, env: dict, timeout_s: float) -> subprocess.CompletedProcess:
    return subprocess.run(
        [str(a) for a in argv],
        cwd=cwd,
        env=env,
        capture_output=True,
        stdin=subprocess.DEVNULL,
        text=True,
        timeout=timeout_s,
        check=False,
    )


def _yaw_rad(obj: ObjectState) -> float:
    qx, qy, qz, qw = obj.orientation
    return math.atan2(2.0 * (qw * qz + qx * qy), 1.0 - 2.0 * (qy * qy + qz * qz))


@pytest.mark.package
def test_wheel_installs_and_runs_outside_the_checkout(tmp_path: Path, default_endpoint) -> None:
    env = {k: v for k, v in os.environ.items() if k not in ("PYTHONPATH", "VIRTUAL_ENV")}
    away = tmp_path / "elsewhere"  # cwd of every installed command: not the checkout
    away.mkdir()
    dist = tmp_path / "dist"
    built = _run(
        [sys.executable, "-m", "pip", "wheel", "--no-deps", "-w", dist, ROOT], away, env, 600
    )
    assert built.returncode == 0, built.stderr
    (wheel,) = dist.glob("rollerctl-*.whl")
    names = zipfile.ZipFile(wheel).namelist()
    assert "rollerctl/description/roller_grasper.urdf" in names and "rollerctl/py.typed" in names
    assert any(n.endswith(".dist-info/licenses/LICENSE") for n in names)
    assert "license" not in built.stderr.lower()  # no deprecated license table warnings

    prefix = tmp_path / "prefix"
    installed = _run(
        ["bash", ROOT / "deploy/install.sh", "--root", prefix, "--wheel", wheel], away, env, 1500
    )
    assert installed.returncode == 0, installed.stdout + installed.stderr
    venv = prefix / "opt/rollerctl/venv"
    rollerctl = venv / "bin/rollerctl"
    where = _run(
        [venv / "bin/python", "-c", "import rollerctl.urdf as u; print(u.__file__, u.URDF_PATH)"],
        away,
        env,
        60,
    )
    module, urdf = where.stdout.split()
    assert module.startswith(str(venv)) and urdf.startswith(str(venv)) and Path(urdf).is_file()

    for command, extra in (("sim", "sim"), ("demo", "sim,viz"), ("view", "viz")):
        missing = _run([rollerctl, command], away, env, 60)  # no PyBullet, matplotlib, viser
        assert missing.returncode == 1, missing.stderr
        assert missing.stderr.count("\n") == 1 and f"'rollerctl[{extra}]'" in missing.stderr
    dof = _run([rollerctl, "analyze", "dof"], away, env, 300)
    assert dof.returncode == 0, dof.stderr
    assert "VVV" in dof.stdout and "HHx" in dof.stdout

    keys = Keys()
    procs = [subprocess.Popen([rollerctl, "controller"], cwd=away, env=env)]
    try:
        with open_session(make_config(connect=[default_endpoint])) as session:
            wait_alive(session, keys, ["controller"], timeout_s=60.0)
            extra = _run([venv / "bin/pip", "install", f"{wheel}[sim]"], away, env, 900)
            assert extra.returncode == 0, extra.stderr
            procs.append(subprocess.Popen([rollerctl, "sim"], cwd=away, env=env))
            truth, _sub = subscribe_latest(session, keys.sim_object, ObjectState)
            assert truth.wait(60.0) is not None, "the installed sim publishes nothing"
            yaw0 = _yaw_rad(truth.get())
            turn = ["--angular", "0", "0", "0.5", "--duration", "2", "--wait", "30"]
            twist = _run([rollerctl, "twist", *turn], away, env, 60)
            assert twist.returncode == 0, twist.stderr
            assert 0.2 < _yaw_rad(truth.get()) - yaw0 < 1.3  # 1 rad; less under load
    finally:
        for proc in procs:
            proc.terminate()
        for proc in procs:
            proc.wait(timeout=10.0)
