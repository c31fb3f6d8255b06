"""Connecting with no flags, failing clearly, and user errors as one line (real processes).

The default endpoint of these tests is a free port (``$ROLLERCTL_ENDPOINT``, set for every
test by ``conftest.default_endpoint``), never the fixed ``tcp/127.0.0.1:7457``.
"""

from __future__ import annotations

import argparse
import math
import os
import subprocess
import sys
import time
from pathlib import Path

import pytest
from conftest import ZenohHub, find_free_port

from rollerctl import __version__
from rollerctl.messages import ObjectState
from rollerctl.transport import (
    DEFAULT_ENDPOINT,
    DefaultEndpoint,
    Keys,
    NetworkPolicyError,
    add_zenoh_arguments,
    config_from_args,
    make_config,
    open_session,
    subscribe_latest,
)

ROOT = Path(__file__).resolve().parents[1]
PY = [sys.executable, "-m", "rollerctl"]


def run(*argv: str, timeout_s: float = 30.0, **env: str) -> subprocess.CompletedProcess[str]:
    """``python -m rollerctl ARGV`` with extra environment variables; output captured."""
    return subprocess.run(
        [*PY, *argv],
        cwd=ROOT,
        capture_output=True,
        stdin=subprocess.DEVNULL,
        text=True,
        timeout=timeout_s,
        check=False,
        env={**os.environ, **env},
    )


def _yaw_rad(obj: ObjectState) -> float:
    qx, qy, qz, qw = obj.orientation
    return math.atan2(2.0 * (qw * qz + qx * qy), 1.0 - 2.0 * (qy * qy + qz * qz))


def _args(*argv: str) -> argparse.Namespace:
    return add_zenoh_arguments(argparse.ArgumentParser()).parse_args(list(argv))


def test_no_flags_plan_the_default_endpoint(default_endpoint: str, monkeypatch) -> None:
    """No endpoint, no file: the default-endpoint plan; any flag or file: a plain config."""
    assert DEFAULT_ENDPOINT == "tcp/127.0.0.1:7457"  # not Zenoh's 7447 (zenohd, rmw_zenohd)
    assert config_from_args(_args()) == DefaultEndpoint(default_endpoint)
    assert not isinstance(config_from_args(_args("--listen", "tcp/127.0.0.1:0")), DefaultEndpoint)
    monkeypatch.setenv("ROLLERCTL_ENDPOINT", "tcp/192.168.1.10:7457")
    with pytest.raises(NetworkPolicyError):
        config_from_args(_args())


@pytest.mark.integration
def test_three_processes_with_no_flags_turn_the_ball(default_endpoint: str, tmp_path) -> None:
    """`rollerctl sim`, `rollerctl controller`, `rollerctl twist --angular 0 0 0.5`: it turns."""
    logs = {name: open(tmp_path / f"{name}.log", "w+") for name in ("sim", "controller")}
    procs = [
        subprocess.Popen([*PY, name], cwd=ROOT, stdout=log, stderr=subprocess.STDOUT)
        for name, log in logs.items()
    ]
    keys = Keys()
    try:
        with open_session(make_config(connect=[default_endpoint])) as session:
            truth, _sub = subscribe_latest(session, keys.sim_object, ObjectState)
            assert truth.wait(60.0) is not None, "no sim/object at the default endpoint"
            twist = run("twist", "--angular", "0", "0", "0.5", "--duration", "2", "--wait", "30")
            assert twist.returncode == 0, twist.stderr
            time.sleep(0.3)
            turned_rad = _yaw_rad(truth.get())
            assert "joined the default endpoint" in twist.stderr
            alive = run("monitor", "--once", "--wait", "1")
            assert alive.returncode == 0, alive.stderr
            assert "controller" in alive.stdout and "sim" in alive.stdout
    finally:
        for proc in procs:
            proc.terminate()
        for proc in procs:
            proc.wait(timeout=10.0)
    text = {name: (log.seek(0), log.read())[1] for name, log in logs.items()}
    # 2 s at 0.5 rad/s is 1 rad; a loaded machine (processes stalled) turns it less
    assert 0.2 < turned_rad < 1.3, (turned_rad, text)  # the right way; less under load
    listening = [
        n for n, t in text.items() if f"listening on the default endpoint {default_endpoint}" in t
    ]
    joined = [n for n, t in text.items() if "joined the default endpoint" in t]
    assert len(listening) == 1 and len(joined) == 1, text


def test_unreachable_connect_fails_within_seconds() -> None:
    """`--connect` to a closed port: one line, exit 1, in about CONNECT_TIMEOUT_S."""
    closed = f"tcp/127.0.0.1:{find_free_port()}"
    start = time.monotonic()
    result = run("monitor", "--once", "--connect", closed)
    elapsed_s = time.monotonic() - start
    assert result.returncode == 1, result.stderr
    assert elapsed_s < 8.0
    assert "Traceback" not in result.stderr
    assert f"connect {closed}" in result.stderr and "--wait-connect" in result.stderr


def test_wait_connect_keeps_retrying_until_the_endpoint_appears() -> None:
    """With --wait-connect the process waits and meets a hub that starts 4 s later."""
    port = find_free_port()
    token_keys = Keys()
    endpoint = f"tcp/127.0.0.1:{port}"
    proc = subprocess.Popen(
        [*PY, "monitor", "--once", "--wait", "7", "--wait-connect", "--connect", endpoint],
        cwd=ROOT,
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
    )
    time.sleep(4.0)  # past CONNECT_TIMEOUT_S
    hub = ZenohHub(port)
    try:
        token = hub.session.liveliness().declare_token(token_keys.alive("sim"))
        out, err = proc.communicate(timeout=20.0)
        token.undeclare()
    finally:
        hub.close()
    assert proc.returncode == 0, err
    assert "│ sim " in out


def test_monitor_once_exits_1_when_nothing_is_alive(zenoh_hub: ZenohHub) -> None:
    result = run("monitor", "--once", "--wait", "0.5", *zenoh_hub.args())
    assert result.returncode == 1
    assert "nothing alive" in result.stdout


def test_zenoh_config_environment_variable_is_honoured(zenoh_hub: ZenohHub, tmp_path) -> None:
    """$ZENOH_CONFIG joins the hub its file names, like --zenoh-config."""
    path = tmp_path / "z.json5"
    path.write_text(f'{{mode: "peer", connect: {{endpoints: ["{zenoh_hub.endpoint}"]}}}}')
    token = zenoh_hub.session.liveliness().declare_token(Keys().alive("sim"))
    try:
        result = run("monitor", "--once", "--wait", "1", ZENOH_CONFIG=str(path))
    finally:
        token.undeclare()
    assert result.returncode == 0, result.stderr
    assert "│ sim " in result.stdout


@pytest.mark.parametrize(
    ("argv", "expected"),
    [
        (["nosuchcommand"], "unknown command 'nosuchcommand'"),
        (["sim", "--radius", "-0.01"], "--radius must be a finite number > 0"),  # after PyBullet
        (["sim", "--mode", "XYZ"], "argument --mode: invalid choice: 'XYZ'"),
        (["sim", "--snapshot", "/etc/passwd/frames"], "/etc/passwd is not a folder"),
        (["sim", "--zenoh-config", "/nonexistent/z.json5"], "zenoh config /nonexistent"),
        (["controller", "--radius", "-0.01"], "--radius: must be a finite number > 0"),
        (["controller", "--rate", "1e9"], "--rate must be within [1, 5000] Hz"),
        (["controller", "--listen", "tcp/" + ".".join(["0"] * 4) + ":1"], "is not loopback"),
        (["bridge", "--config", "/nonexistent/bridge.toml"], "configuration refused"),
        (["bridge", "--bogus"], "unrecognized arguments: --bogus"),
        (["twist", "--connect", "tcp/10.0.0.1:7447"], "is not loopback"),
        (["twist", "--linear", "1", "2"], "--linear: expected 3 arguments"),
        (["twist", "--angular", "0", "0", "99"], "out_of_range"),
        (["sim", "--start", "open", "--object-at", "0", "nan", "0.09"], "--object-at: 'nan'"),
        (["grasp", "--mode", "XYZ"], "argument --mode: invalid choice: 'XYZ'"),
        (["grasp", "--radius", "-0.03"], "--radius: must be a finite number > 0"),
        (["release", "--wait-timeout", "0"], "--wait-timeout: must be a finite number > 0"),
        (["open", "--bogus"], "unrecognized arguments: --bogus"),
        (["pickup", "--radius", "-0.03"], "--radius: must be a finite number > 0"),
        (["pickup", "--mode", "VVV"], "unrecognized arguments: --mode VVV"),
        (["sim", "--object-on-table", "0", "0"], "--object-on-table needs --start open"),
        (["sim", "--start", "open", "--object-on-table", "0", "nan"], "--object-on-table: 'nan'"),
        (["pickup-matrix", "--radius", "0.2"], "--radius must be in [0.005, 0.1] m"),
        (["mode"], "the following arguments are required: MODE"),
        (["mode", "XYZ"], "unknown_mode"),
        (["mode", "HHx", "--transition-timeout", "-1"], "--transition-timeout: must be a finite"),
        (["monitor", "--zenoh-config", "/nonexistent/z.json5"], "zenoh config /nonexistent"),
        (["monitor", "--rate", "0"], "--rate: must be a finite number > 0"),
        (["view", "--port", "70000"], "--port must be in [0, 65535]"),
        (["teleop"], "stdin is not a terminal"),
        (["teleop", "--linear", "0"], "--linear: must be a finite number > 0"),
        (["ros", "--domain-id", "999"], "--domain-id 999"),
        (["ros", "--ros-router", "tcp/192.0.2.1:7447"], "is not loopback"),
        (["record"], "the following arguments are required: --out"),
        (["record", "--out", "/nonexistent/run.mcap"], "no folder /nonexistent"),
        (["record", "--out", "/tmp"], "/tmp is a folder, not a file"),
        (["analyze", "nothing"], "argument what: invalid choice: 'nothing'"),
        (["analyze", "dof", "--radius", "-1"], "--radius: must be a finite number > 0"),
        (["evaluate", "--motions", "VVV:QQ+"], "motion 'VVV:QQ+'"),
        (["bench", "--ticks", "0"], "--ticks: must be a whole number > 0"),
        (["demo", "--speed", "0"], "--speed: must be a finite number > 0"),
        (["demo", "--out", "/etc/passwd/demo"], "/etc/passwd is not a folder"),
    ],
)
def test_user_errors_are_one_line_and_exit_2(argv: list[str], expected: str) -> None:
    """Every command: a user error is exactly one line on stderr, nothing on stdout, exit 2."""
    result = run(*argv)
    assert result.returncode == 2, result.stderr
    lines = result.stderr.splitlines()
    assert len(lines) == 1, result.stderr  # no usage block, no banner, no traceback
    assert expected in lines[0] and lines[0].startswith("rollerctl"), lines[0]
    assert result.stdout == ""


def test_version_through_python_m() -> None:
    """`python -m rollerctl --version` prints the package version."""
    result = run("--version")
    assert result.returncode == 0 and result.stdout.strip() == f"rollerctl {__version__}"


def test_pybullet_banner_is_not_printed() -> None:
    """PyBullet's build banner goes nowhere: stdout is the program's, stderr its messages."""
    code = (
        "from rollerctl.sim.scene import ObjectSpec, Scene; "
        "Scene(ObjectSpec.sphere(0.03, 0.05, 1.0))"
    )
    result = subprocess.run(
        [sys.executable, "-c", code], cwd=ROOT, capture_output=True, text=True, timeout=60
    )
    assert result.returncode == 0, result.stderr
    assert result.stdout == ""
    assert "pybullet" not in result.stderr
