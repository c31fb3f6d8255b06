"""Run an emulator as its own process and talk to its control channel (stdin/stdout lines)."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path
from typing import Any

HERE = Path(__file__).resolve().parent


class EmulatorProcess:
    """``python3 tests/emulators/<script> --link PATH ...``; ``command()`` returns the reply."""

    def __init__(self, script: str, link_path: str, *args: str) -> None:
        self.link_path = link_path
        self.proc = subprocess.Popen(
            [sys.executable, str(HERE / script), "--link", link_path, *args],
            stdin=subprocess.PIPE,
            stdout=subprocess.PIPE,
            text=True,
            bufsize=1,
        )
        ready = self._readline()
        if ready.get("ready") is not True:
            raise RuntimeError(f"emulator {script} did not start: {ready}")

    def _readline(self) -> dict[str, Any]:
        assert self.proc.stdout is not None
        line = self.proc.stdout.readline()
        if not line:
            raise RuntimeError(f"emulator exited with {self.proc.poll()}")
        return json.loads(line)

    def command(self, line: str) -> dict[str, Any]:
        """Send one control line (e.g. ``"state"``, ``"vanish"``) and return the reply."""
        assert self.proc.stdin is not None
        self.proc.stdin.write(line + "\n")
        self.proc.stdin.flush()
        return self._readline()

    def close(self) -> None:
        """Stop the emulator."""
        if self.proc.poll() is None:
            try:
                self.command("quit")
            except (RuntimeError, BrokenPipeError, OSError):
                pass
            try:
                self.proc.wait(timeout=2)
            except subprocess.TimeoutExpired:
                self.proc.kill()
                self.proc.wait()

    def __enter__(self) -> EmulatorProcess:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


def bridge_config_text(
    dxl_link: str,
    mcu_link: str,
    latency_timer_ms: float = 40.0,
    bus_watchdog_ms: int = 300,
    **bridge: float,
) -> str:
    """A bridge TOML for the emulators: the shipped example with the pty links as ports.

    The emulators are Python processes on a shared CI machine (2 vCPUs, where a process can
    be descheduled for tens of ms), hence wider timing budgets than the robot's:
    ``latency_timer_ms`` 40 ms (the SDK then waits 82 ms for a reply; robot: 1 ms) and
    ``bus_watchdog_ms`` 300 ms (robot: 100 ms).
    """
    text = (HERE.parent.parent / "deploy" / "bridge.toml").read_text()
    text = text.replace('"/dev/rollerctl-dxl"', json.dumps(dxl_link))
    text = text.replace('"/dev/rollerctl-mcu"', json.dumps(mcu_link))
    text = text.replace("latency_timer_ms = 1.0", f"latency_timer_ms = {latency_timer_ms!r}")
    text = text.replace("bus_watchdog_ms = 100", f"bus_watchdog_ms = {bus_watchdog_ms!r}")
    for key, value in bridge.items():
        lines = [ln for ln in text.splitlines() if not ln.startswith(f"{key} =")]
        index = lines.index("[bridge]") + 1
        lines.insert(index, f"{key} = {value!r}")
        text = "\n".join(lines) + "\n"
    return text
