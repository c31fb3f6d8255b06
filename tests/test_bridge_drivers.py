"""Drivers against the protocol emulators on pseudo-terminals (real bytes, real SDK)."""

from __future__ import annotations

import math
import time

import pytest
from emulators.harness import EmulatorProcess
from rollerctl.services.bridge_config import DynamixelConfig, JointConfig, McuConfig
from rollerctl.services.drivers.base import DeviceFault, JointMap, JointTarget
from rollerctl.services.drivers.dynamixel import DynamixelDriver
from rollerctl.services.drivers.mcu import McuDriver

from rollerctl.params import limits_of

# The emulator is a Python process on a shared CI machine: give its replies 16 ms of USB
# latency budget (the SDK waits 2 x latency + 2 ms), the robot uses 1 ms.
LATENCY_MS = 40.0  # the SDK waits ~2x this for a reply: room for a descheduled emulator


def _joint(name: str, address: int, direction: int = 1, offset: float = 0.0) -> JointConfig:
    return JointConfig(name, address, JointMap(offset, direction), limits_of(name))


@pytest.fixture
def dxl(tmp_path):
    """An XM430 bus emulator with IDs 1-3 and a driver for it (proximal_2 mirrored)."""
    link = str(tmp_path / "ttyDXL")
    with EmulatorProcess("xm430_bus.py", link, "--ids", "1,2,3") as emu:
        joints = [
            _joint("proximal_1", 1),
            _joint("proximal_2", 2, direction=-1),
            _joint("proximal_3", 3, offset=0.1),
        ]
        driver = DynamixelDriver(
            DynamixelConfig(port=link, bus_watchdog_ms=200, latency_timer_ms=LATENCY_MS), joints
        )
        driver.open()
        yield emu, driver
        driver.close()


@pytest.fixture
def mcu(tmp_path):
    """A microcontroller emulator and a driver for it (roller_2 mirrored)."""
    link = str(tmp_path / "ttyMCU")
    with EmulatorProcess("mcu_emulator.py", link) as emu:
        pivots = [_joint(f"pivot_{i}", i) for i in (1, 2, 3)]
        rollers = [
            _joint("roller_1", 1),
            _joint("roller_2", 2, direction=-1),
            _joint("roller_3", 3),
        ]
        driver = McuDriver(McuConfig(port=link), pivots, rollers)
        driver.open()
        yield emu, driver
        driver.close()


def _servos(emu: EmulatorProcess) -> dict:
    return emu.command("state")["servos"]


def test_xm430_setup_registers(dxl):
    """Open sets mode 5, Return Delay 0, the indirect map, torque on and the Bus Watchdog."""
    emu, _ = dxl
    for servo in _servos(emu).values():
        assert servo["operating_mode"] == 5
        assert servo["return_delay"] == 0
        assert servo["torque_enable"] == 1
        assert servo["bus_watchdog"] == 10  # 200 ms / 20 ms
        assert servo["indirect_address"][:6] == [102, 103, 116, 117, 118, 119]
        assert servo["indirect_address"][6:8] == [70, 98]
        assert servo["n_refused"] == 0


def test_xm430_command_scaling_and_state(dxl):
    """Positions become pulses (direction and offset applied), effort becomes Goal Current."""
    emu, driver = dxl
    targets = {
        "proximal_1": JointTarget(0.5, 0.0, 0.5),
        "proximal_2": JointTarget(0.5, 0.0, 2.0),
        "proximal_3": JointTarget(-0.2, 0.0, 0.0),  # effort 0: the configured default 0.3 N·m
    }
    deadline = time.monotonic() + 3.0
    state: dict = {}
    while time.monotonic() < deadline:
        driver.write(targets)
        reading = driver.read()  # {} for a lost reply (counted): read again
        if len(reading) == 3:
            state = reading
            if all(abs(state[n].position_rad - t.position_rad) < 0.01 for n, t in targets.items()):
                break
        time.sleep(0.002)
    servos = _servos(emu)
    pulse = lambda rad: 2048 + round(rad * 4096 / (2 * math.pi))  # noqa: E731
    assert servos["1"]["goal_position"] == pulse(0.5)
    assert servos["2"]["goal_position"] == pulse(-0.5)
    assert servos["3"]["goal_position"] == pulse(-0.2 + 0.1)
    assert servos["1"]["goal_current"] == round(0.5 / 1.78 / 2.69e-3)
    assert servos["2"]["goal_current"] == round(2.0 / 1.78 / 2.69e-3)
    assert servos["3"]["goal_current"] == round(0.3 / 1.78 / 2.69e-3)
    for name, target in targets.items():
        assert state[name].position_rad == pytest.approx(target.position_rad, abs=0.01)


def test_xm430_goal_outside_limits_never_reaches_the_servo(dxl):
    """An unclamped absurd target is clamped by the driver to the position limits it set."""
    emu, driver = dxl
    driver.write({"proximal_1": JointTarget(3.0, 0.0, 1.0)})
    servo = _servos(emu)["1"]
    assert servo["n_refused"] == 0
    assert servo["goal_position"] == 2048 + round(
        limits_of("proximal_1").upper_rad * 4096 / (2 * math.pi)
    )


def test_xm430_overload_is_a_named_fault_and_needs_a_power_cycle(dxl):
    """Overload bit: DeviceFault naming the joint; open() refuses until the servo is reset."""
    emu, driver = dxl
    emu.command("overload 2")
    with pytest.raises(DeviceFault, match=r"proximal_2.*overload") as info:
        driver.read()
    assert info.value.joints == ("proximal_2",)
    driver.close()
    with pytest.raises(DeviceFault, match="overload"):
        driver.open()
    emu.command("clear 2")
    driver.open()
    assert set(driver.read()) == {"proximal_1", "proximal_2", "proximal_3"}


def test_xm430_silent_servo_and_corrupt_reply(dxl):
    """One lost/corrupt reply is counted; three in a row are a fault naming the servo."""
    emu, driver = dxl
    emu.command("silence 3")
    assert driver.read() == {} and driver.read() == {}  # counted, not yet a fault
    with pytest.raises(DeviceFault, match=r"proximal_3 \(id 3\) in 3 consecutive"):
        driver.read()
    emu.command("unsilence 3")
    driver.open()  # what the bridge does to recover (its watchdog may have tripped meanwhile)
    assert len(driver.read()) == 3
    errors = driver.counters()["dxl_comm_errors"]
    emu.command("corrupt 1")
    assert driver.read() == {}
    assert len(driver.read()) == 3
    assert driver.counters()["dxl_comm_errors"] == errors + 1
    emu.command("corrupt 9")  # 3 sync reads x 3 status packets
    driver.read(), driver.read()
    with pytest.raises(DeviceFault, match="proximal_1"):
        driver.read()


def test_xm430_bus_watchdog_trips_when_the_host_goes_silent(dxl):
    """Silent host: the servo's watchdog trips, goals are refused, the driver says so."""
    emu, driver = dxl
    time.sleep(0.5)
    assert all(s["bus_watchdog"] == 0xFF for s in _servos(emu).values())
    driver.write({"proximal_1": JointTarget(0.3, 0.0, 1.0)})
    with pytest.raises(DeviceFault, match="watchdog"):
        driver.read()
    driver.open()  # recovery re-arms it
    driver.read()
    assert all(s["bus_watchdog"] == 10 for s in _servos(emu).values())


def test_xm430_port_vanishes_and_returns(dxl):
    """Unplugged: DeviceFault (no crash); plugged back: open() succeeds again."""
    emu, driver = dxl
    emu.command("vanish")
    with pytest.raises(DeviceFault):
        for _ in range(3):
            driver.write({})
            driver.read()
    driver.close()
    with pytest.raises(DeviceFault, match="cannot open"):
        driver.open()
    emu.command("restore")
    driver.open()
    assert len(driver.read()) == 3


def test_a_held_port_is_refused_with_a_clear_error(dxl, mcu):
    """Both ports are opened exclusively: a second driver on one is a named DeviceFault."""
    for (_emu, driver), make in (
        (dxl, lambda d: DynamixelDriver(d.config, list(d._joints.values()))),
        (mcu, lambda d: McuDriver(d.config, [], [])),
    ):
        second = make(driver)
        with pytest.raises(DeviceFault, match="another process holds it"):
            second.open()
        assert driver.read()  # the first one still talks to its device
        driver.close()
        second.open()  # free once the first lets go
        second.close()


def test_mcu_command_scaling_and_encoder(mcu):
    """Pivot angles and roller rates reach the firmware in mrad; counts come back as radians."""
    emu, driver = mcu
    t0 = time.monotonic()  # the host zeroes the encoders on its first telemetry: at rest
    while not driver.read() and time.monotonic() - t0 < 1.0:
        time.sleep(0.002)
    t0 = time.monotonic()
    while time.monotonic() - t0 < 0.3:
        driver.write({"pivot_1": JointTarget(0.75, 0, 0), "roller_2": JointTarget(0, 2.0, 0)})
        state = driver.read()
        time.sleep(0.004)
    firmware = emu.command("state")
    assert firmware["pivot_mrad"][0] == 750
    assert firmware["roller_cmd_mrad_s"] == [0, -2000, 0]
    assert state["pivot_1"].position_rad == pytest.approx(0.75)
    assert state["roller_2"].velocity_rad_s == pytest.approx(2.0)
    # Stopped, the counts stand still: the host's angle and the firmware's count compare
    # at the same instant (while turning, the firmware counts on between the two reads).
    t0 = time.monotonic()
    while time.monotonic() - t0 < 0.1:
        driver.write({"pivot_1": JointTarget(0.75, 0, 0), "roller_2": JointTarget(0, 0.0, 0)})
        state = driver.read()
        time.sleep(0.004)
    assert state["roller_2"].velocity_rad_s == 0.0
    expected = -emu.command("state")["counts"][1] / 1200 * 2 * math.pi
    assert state["roller_2"].position_rad == pytest.approx(expected, abs=2 * math.pi / 1200)
    assert state["roller_2"].position_rad > 0.3


def test_mcu_stop_and_firmware_heartbeat(mcu):
    """CMD_STOP zeroes the rollers; a silent host makes the firmware stop them by itself."""
    emu, driver = mcu
    driver.write({"roller_1": JointTarget(0, 5.0, 0)})
    driver.hold()
    time.sleep(0.02)
    assert emu.command("state")["roller_cmd_mrad_s"] == [0, 0, 0]
    driver.write({"roller_1": JointTarget(0, 5.0, 0)})
    time.sleep(0.02)
    assert emu.command("state")["roller_cmd_mrad_s"][0] == 5000
    time.sleep(0.25)  # host silent for > 0.1 s
    firmware = emu.command("state")
    assert firmware["roller_cmd_mrad_s"] == [0, 0, 0]
    assert firmware["heartbeat_trips"] == 1
    assert firmware["flags"] & 1


def test_mcu_faults(mcu):
    """Corrupt telemetry is skipped; silence, overcurrent and a vanished port are faults."""
    emu, driver = mcu
    emu.command("corrupt 3")
    deadline = time.monotonic() + 2.0
    while driver.counters()["mcu_crc_errors"] < 3 and time.monotonic() < deadline:
        driver.read()
        time.sleep(0.005)
    assert driver.counters()["mcu_crc_errors"] == 3
    emu.command("mute")
    driver.read()  # drain what was sent before the mute
    time.sleep(0.15)
    with pytest.raises(DeviceFault, match="no valid telemetry"):
        driver.read()
    emu.command("unmute")
    time.sleep(0.02)
    driver.read()
    emu.command("overcurrent 2")
    time.sleep(0.02)
    with pytest.raises(DeviceFault, match="roller2_overcurrent"):
        driver.read()
    emu.command("vanish")
    with pytest.raises(DeviceFault):
        for _ in range(50):
            driver.write({})
            driver.read()
            time.sleep(0.005)
    driver.close()
    emu.command("restore")
    driver.open()
