"""The bridge configuration: the shipped example loads; every kind of mistake names its field."""

from __future__ import annotations

import math
import subprocess
import sys
import tomllib
from pathlib import Path

import pytest
from rollerctl.services.bridge import clamp_command
from rollerctl.services.bridge_config import ConfigError, load_config, parse_config

from rollerctl.messages import JointCommand
from rollerctl.params import JOINT_NAMES, limits_of

ROOT = Path(__file__).resolve().parent.parent
EXAMPLE = ROOT / "deploy" / "bridge.toml"


def _example() -> dict:
    return tomllib.loads(EXAMPLE.read_text())


def test_example_config_loads_with_every_joint():
    """deploy/bridge.toml is valid and maps all nine joints."""
    config = load_config(EXAMPLE)
    assert set(config.joints) == set(JOINT_NAMES)
    assert config.joints["proximal_2"].mapping.direction == -1
    assert config.cmd_timeout_s <= 0.1
    assert config.dynamixel.return_delay_time_us == 0


def _refused(mutate, field: str) -> None:
    data = _example()
    mutate(data)
    with pytest.raises(ConfigError) as info:
        parse_config(data)
    assert info.value.field == field, str(info.value)


@pytest.mark.parametrize(
    ("mutate", "field"),
    [
        (lambda d: d["joints"]["proximal_2"].pop("id"), "joints.proximal_2.id"),
        (lambda d: d["joints"].pop("roller_3"), "joints.roller_3"),
        (lambda d: d["joints"]["pivot_1"].update(direction=2), "joints.pivot_1.direction"),
        (lambda d: d["joints"]["pivot_1"].update(channel=4), "joints.pivot_1.channel"),
        (lambda d: d["joints"]["proximal_3"].update(id=1), "joints.proximal_3.id"),
        (lambda d: d["joints"]["proximal_1"].update(upper_rad=2.0), "joints.proximal_1.upper_rad"),
        (
            lambda d: d["joints"]["roller_1"].update(velocity_rad_s=99.0),
            "joints.roller_1.velocity_rad_s",
        ),
        (lambda d: d["joints"]["pivot_2"].update(gear_ratio=-1.0), "joints.pivot_2.gear_ratio"),
        (
            lambda d: d["joints"]["pivot_2"].update(zero_ofset_rad=0.1),
            "joints.pivot_2.zero_ofset_rad",
        ),
        (lambda d: d["dynamixel"].pop("port"), "dynamixel.port"),
        (lambda d: d["dynamixel"].update(baudrate="fast"), "dynamixel.baudrate"),
        (lambda d: d["dynamixel"].update(current_limit_a=10.0), "dynamixel.current_limit_a"),
        (lambda d: d["bridge"].update(cmd_timeout_s=0.5), "bridge.cmd_timeout_s"),
        (lambda d: d["bridge"].update(rate_hz=math.nan), "bridge.rate_hz"),
        (lambda d: d.pop("mcu"), "mcu"),
        (lambda d: d.update(extra={}), "extra"),
    ],
)
def test_bad_field_is_refused_by_name(mutate, field):
    """A missing, mistyped, out-of-range, duplicate or unknown field is named in the error."""
    _refused(mutate, field)


def test_tightened_limits_are_kept():
    """Limits may be tightened in the file; the tighter values are used."""
    data = _example()
    data["joints"]["proximal_1"].update(lower_rad=-0.1, upper_rad=0.5, effort=2.0)
    joint = parse_config(data).joints["proximal_1"]
    assert (joint.limits.lower_rad, joint.limits.upper_rad, joint.limits.effort) == (-0.1, 0.5, 2.0)


def test_bridge_refuses_a_bad_file_at_start(tmp_path):
    """`rollerctl bridge --config bad.toml` exits 2 naming the field, before touching a port."""
    bad = tmp_path / "bridge.toml"
    bad.write_text(EXAMPLE.read_text().replace("id = 2\n", ""))
    result = subprocess.run(
        [sys.executable, "-m", "rollerctl.cli", "bridge", "--config", str(bad)],
        cwd=ROOT,
        capture_output=True,
        text=True,
        timeout=60,
    )
    assert result.returncode == 2
    assert "joints.proximal_2.id: missing" in result.stderr


def test_clamp_command_to_limits():
    """Every target is clamped again at the bridge: position, velocity and effort."""
    config = load_config(EXAMPLE)
    command = JointCommand(
        name=["proximal_1", "pivot_2", "roller_1"],
        position=[5.0, 1.0, 1e6],
        velocity=[0.0, 0.0, -50.0],
        effort=[-80.0, 0.0, 0.0],
    )
    clamped = clamp_command(command, config)
    assert clamped.targets["proximal_1"].position_rad == limits_of("proximal_1").upper_rad
    assert clamped.targets["proximal_1"].effort == config.grip_effort_max_nm  # 80 -> 0.5
    assert clamped.targets["pivot_2"].position_rad == 0.0
    assert clamped.targets["roller_1"].velocity_rad_s == -limits_of("roller_1").velocity_rad_s
    assert clamped.targets["roller_1"].position_rad == 1e6  # continuous: not a position joint
    assert clamped.clamped == 4
