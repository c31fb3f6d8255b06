"""The ``rollerctl`` command: one subcommand per module, imported only when it runs."""

from __future__ import annotations

import importlib
import os
import sys

from rollerctl import __version__
from rollerctl.exceptions import RollerctlError, UsageError

__all__ = ["COMMANDS", "EXTRAS", "main"]

# name -> (module exposing ``main(argv) -> int``, one-line help)
#: name -> ("module" or "module:function" whose ``main``-like entry takes argv, help).
COMMANDS: dict[str, tuple[str, str]] = {
    "demo": ("rollerctl.commands.demo", "headless demo: sim + controller + scripted manipulation"),
    "sim": (
        "rollerctl.sim.process",
        "headless PyBullet simulator of the hand (stands in for the bridge)",
    ),
    "controller": ("rollerctl.services.controller", "the per-tick QP controller service"),
    "bridge": (
        "rollerctl.services.bridge",
        "hardware bridge: Dynamixel bus + roller/pivot microcontroller",
    ),
    "hub": (
        "rollerctl.commands.hub",
        "a Zenoh router holding no keys: the LAN hub (docs/deploy.md)",
    ),
    "twist": ("rollerctl.commands.twist", "publish a desired object twist for a duration"),
    "mode": (
        "rollerctl.commands.mode",
        "switch the configuration (Table II) and wait until it is in force",
    ),
    "grasp": ("rollerctl.commands.grasp", "close the hand on the object and wait until it holds"),
    "release": ("rollerctl.commands.grasp:main_release", "let go of the object (hand open)"),
    "open": ("rollerctl.commands.grasp:main_open", "open the hand"),
    "pickup": (
        "rollerctl.commands.grasp:main_pickup",
        "draw a ball up from a table into the grasp (Fig. 8) and wait until it holds",
    ),
    "monitor": ("rollerctl.commands.monitor", "live table of joints, object and status"),
    "ros": ("rollerctl.ros.adapter", "the hand as a ROS 2 node (rmw_zenoh conventions)"),
    "record": ("rollerctl.ros.record", "record every key of a running system to MCAP"),
    "view": ("rollerctl.commands.view", "the hand live in a browser, with a control panel"),
    "teleop": (
        "rollerctl.commands.teleop",
        "drive the object from the keyboard (or a 6-DoF mouse)",
    ),
    "analyze": ("rollerctl.analysis", "model analyses: `analyze dof` derives Table II"),
    "bench": ("rollerctl.commands.bench", "controller tick benchmark against qpsolvers and pink"),
    "evaluate": ("rollerctl.commands.evaluate", "lockstep matrix: balls × motions, transitions"),
    "pickup-matrix": (
        "rollerctl.commands.pickup_matrix",
        "lockstep matrix of the draw-in pick-up: sizes × offsets",
    ),
    "goals": ("rollerctl.commands.goals", "orientation goals planned and executed in lockstep"),
    "planner": (
        "rollerctl.services.planner",
        "orientation goals over Zenoh, run through cmd/twist and cmd/mode",
    ),
    "goto": ("rollerctl.commands.goto", "send an orientation goal to the planner and follow it"),
}


# optional dependency (module name) -> the extra that installs it (pyproject.toml)
EXTRAS: dict[str, str] = {
    "pybullet": "sim",
    "serial": "hw",
    "dynamixel_sdk": "hw",
    "matplotlib": "viz",
}


def _usage() -> str:
    lines = [
        "usage: rollerctl [--version] COMMAND [options]   (rollerctl COMMAND --help for each)",
        "",
    ]
    lines += [f"  {name:<11} {text}" for name, (_, text) in COMMANDS.items()]
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> int:
    """Dispatch ``rollerctl COMMAND ...`` to ``COMMAND``'s module.

    A :class:`~rollerctl.exceptions.UsageError` that a command lets out (a bad endpoint, an
    unreadable config file) becomes one line on stderr and exit code 2; any other
    :class:`~rollerctl.exceptions.RollerctlError` (an endpoint that cannot be reached, a
    missing optional dependency) one line and exit code 1, as do a missing module of an
    extra (:data:`EXTRAS`, naming the extra) and a file that cannot be opened or written
    (its name and why); Ctrl-C exit code 130.
    """
    args = sys.argv[1:] if argv is None else argv
    if not args or args[0] in ("-h", "--help", "help"):
        print(_usage())
        return 0
    if args[0] in ("-V", "--version"):
        print(f"rollerctl {__version__}")
        return 0
    name, rest = args[0], args[1:]
    if name not in COMMANDS:
        print(
            f"rollerctl: error: unknown command {name!r} (rollerctl --help lists them)",
            file=sys.stderr,
        )
        return 2
    try:
        module_name, _, entry = COMMANDS[name][0].partition(":")
        module = importlib.import_module(module_name)
        return int(getattr(module, entry or "main")(rest) or 0)
    except UsageError as error:
        print(f"rollerctl {name}: error: {error}", file=sys.stderr)
        return 2
    except RollerctlError as error:
        print(f"rollerctl {name}: {error}", file=sys.stderr)
        return 1
    except KeyboardInterrupt:
        return 130
    except BrokenPipeError:  # stdout closed early (`rollerctl analyze dof | head`)
        os.dup2(os.open(os.devnull, os.O_WRONLY), sys.stdout.fileno())  # no error at exit
        return 1
    except OSError as error:  # a file the command could not open or write, named
        if error.filename is None:
            raise
        print(f"rollerctl {name}: {error.filename}: {error.strerror}", file=sys.stderr)
        return 1
    except ModuleNotFoundError as error:
        extra = EXTRAS.get((error.name or "").split(".")[0])
        if extra is None:
            raise
        print(
            f"rollerctl {name}: needs {error.name}, from the {extra!r} extra: "
            f"pip install 'rollerctl[{extra}]'",
            file=sys.stderr,
        )
        return 1


if __name__ == "__main__":
    raise SystemExit(main())
