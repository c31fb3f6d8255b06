"""`rollerctl view` in a real browser: sim, controller and view as processes, headless Chromium.

The page is loaded in Debian's ``chromium`` (software WebGL), screenshotted, and the
screenshot is read back: the hand must be drawn (the palm's bluish grey, the links' blue),
and the drawn estimate of the ball must move on screen as the controller's estimate moves
under a published twist (direction and length predicted from the camera of
:mod:`rollerctl.viewer` and the object states on the wire).
"""

from __future__ import annotations

import contextlib
import logging
import math
import signal
import socket
import subprocess
import sys
import time
import urllib.request
from collections.abc import Callable, Iterator
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pinocchio as pin
import pytest
import zenoh
from browser import CHROMIUM, Browser

from rollerctl import viewer
from rollerctl.commands import view
from rollerctl.commands.demo import Processes, free_port
from rollerctl.messages import GoalCommand, GoalFeedback, ModeCommand, ObjectState, Status, Twist
from rollerctl.transport import (
    Keys,
    Latest,
    MessagePublisher,
    make_config,
    open_session,
    subscribe_latest,
    wait_alive,
)

pytestmark = pytest.mark.integration

WINDOW_PX = (960, 600)  # width, height of the page (the canvas fills it; small: software GL)
SCENE_MAX_X_PX = 620  # the control panel floats right of this column
NOTICE_PX = (320, 160)  # viser's "software WebGL" notice covers this top-left corner
FOV_RAD = math.radians(75.0)  # viser's default vertical field of view


def scene_area(rgb: np.ndarray) -> np.ndarray:
    """Mask of the pixels that show the 3D scene (not the panel, not the notice)."""
    area = np.ones(rgb.shape[:2], dtype=bool)
    area[:, SCENE_MAX_X_PX:] = False
    area[: NOTICE_PX[1], : NOTICE_PX[0]] = False
    return area


def magenta_mask(rgb: np.ndarray) -> np.ndarray:
    """Pixels of the estimated ball (see-through magenta over anything) in the scene area."""
    r, g, b = rgb[..., 0], rgb[..., 1], rgb[..., 2]
    return (r - g > 35.0) & (b - g > 20.0) & (r > 100.0) & scene_area(rgb)


def hand_pixels(rgb: np.ndarray) -> tuple[int, int]:
    """Counts of the palm's bluish grey and of the pivot links' blue in the scene area.

    The grid and the background are neutral grey and white; the palm is (64, 64, 71) and
    the links (77, 115, 204) in the URDF, lit anywhere from darker to lighter.
    """
    r, g, b = rgb[..., 0], rgb[..., 1], rgb[..., 2]
    area = scene_area(rgb)
    palm = (b - r >= 6.0) & (b - r <= 30.0) & (np.abs(r - g) < 6.0) & (r < 175.0) & area
    blue = (b - r > 80.0) & (b > 150.0) & (g < b) & area
    return int(palm.sum()), int(blue.sum())


def top_px(mask: np.ndarray, rows: int = 6) -> np.ndarray:
    """(x, y) pixel of the top of a sphere's silhouette: mean x of its top rows, top row.

    The fingers hold the ball from the sides and below; its top is never hidden, unlike its
    centroid, which the rollers in front of it shift as they move.
    """
    ys, xs = np.nonzero(mask)
    top = ys.min()
    return np.array([xs[ys < top + rows].mean(), float(top)])


def projected_shift_px(start_G: np.ndarray, end_G: np.ndarray) -> np.ndarray:
    """Screen shift (x right, y down) [px] of a point moving from start to end, viser's camera."""
    eye = np.array(viewer.CAMERA_POSITION_G)
    forward = np.array(viewer.CAMERA_LOOK_AT_G) - eye
    forward /= np.linalg.norm(forward)
    right = np.cross(forward, [0.0, 0.0, 1.0])
    right /= np.linalg.norm(right)
    up = np.cross(right, forward)
    focal_px = 0.5 * WINDOW_PX[1] / math.tan(0.5 * FOV_RAD)

    def pixel(p: np.ndarray) -> np.ndarray:
        d = p - eye
        depth = d @ forward
        return focal_px * np.array([d @ right, -(d @ up)]) / depth

    return pixel(end_G) - pixel(start_G)


def wait_for(
    condition: Callable[[], object], timeout_s: float, what: str, poll_s: float = 0.2
) -> object:
    """Poll ``condition`` until it returns something truthy; fail naming ``what``."""
    deadline = time.monotonic() + timeout_s
    while not (value := condition()):
        assert time.monotonic() < deadline, f"{what} not within {timeout_s:g} s"
        time.sleep(poll_s)
    return value


@dataclass
class ViewSystem:
    """Sim, controller and view processes, a client session and a browser on the page."""

    keys: Keys
    session: zenoh.Session
    browser: Browser
    url: str
    estimate: Latest[ObjectState]
    status: Latest[Status]
    tmp: Path


def _wait_http(url: str, timeout_s: float, log: Path) -> None:
    def up() -> bool:
        try:
            with urllib.request.urlopen(url, timeout=1.0) as reply:
                return reply.status == 200
        except OSError:
            return False

    if not wait_for(up, timeout_s, "the page", poll_s=0.1):
        raise AssertionError(log.read_text())


@pytest.fixture(scope="module")
def system(tmp_path_factory: pytest.TempPathFactory) -> Iterator[ViewSystem]:
    if CHROMIUM is None:
        pytest.skip("no chromium on PATH (Debian: apt-get install chromium; .ci/run does)")
    tmp = tmp_path_factory.mktemp("view")
    zenoh_port, http_port, devtools_port = free_port(), free_port(), free_port()
    keys = Keys(f"test/view{zenoh_port}")
    endpoint = f"tcp/127.0.0.1:{zenoh_port}"
    url = f"http://127.0.0.1:{http_port}"
    view_cmd = [sys.executable, "-m", "rollerctl.cli", "view", "--connect", endpoint]
    view_cmd += ["--prefix", keys.prefix, "--port", str(http_port)]
    with contextlib.ExitStack() as stack:
        stack.enter_context(
            Processes(zenoh_port, tmp, mode="VVV", prefix=keys.prefix, planner=True)
        )
        with open(tmp / "view.log", "w") as log:
            view = subprocess.Popen(view_cmd, stdout=log, stderr=subprocess.STDOUT)
        stack.callback(_stop, view)
        session = stack.enter_context(open_session(make_config(connect=[endpoint])))
        estimate, _s1 = subscribe_latest(session, keys.state_object, ObjectState)
        status, _s2 = subscribe_latest(session, keys.status("view"), Status)
        wait_alive(session, keys, ["view"], timeout_s=60.0)
        _wait_http(url, 20.0, tmp / "view.log")
        # The page loads (software WebGL: seconds) while the sim and the controller start.
        browser = Browser(url, tmp / "profile", *WINDOW_PX, devtools_port)
        stack.callback(browser.close)
        wait_alive(session, keys, ["sim", "controller", "planner"], timeout_s=60.0)
        assert estimate.wait(10.0) is not None, "no state/object from the controller"
        yield ViewSystem(keys, session, browser, url, estimate, status, tmp)


def _stop(proc: subprocess.Popen) -> None:
    if proc.poll() is None:
        proc.send_signal(signal.SIGTERM)
    try:
        proc.wait(timeout=5.0)
    except subprocess.TimeoutExpired:
        proc.kill()


def _drawn(system: ViewSystem, name: str) -> np.ndarray:
    """A screenshot once the ball and the hand are drawn (saved as ``name``.png)."""

    def ready() -> tuple[np.ndarray] | None:
        rgb = system.browser.screenshot(system.tmp / f"{name}.png")
        drawn = magenta_mask(rgb).sum() > 2500 and hand_pixels(rgb)[0] > 10000
        return (rgb,) if drawn else None

    # Seconds when the machine is idle; the bound is for software WebGL on a loaded machine.
    return wait_for(ready, 60.0, f"the hand and the ball drawn ({name}.png)", poll_s=0.5)[0]


PAGE_TEXT = "document.body.innerText"
GOAL_BAR = """(() => {
  const bars = [...document.querySelectorAll('[role=progressbar]')];
  return bars.length ? Number(bars[0].getAttribute('aria-valuenow')) : null;
})()"""


def test_goal_folder_shows_the_plan_running_then_done(system: ViewSystem) -> None:
    """A goal through the planner: the page names the running segment, then the goal done.

    Runs first, on the ball where the grasp put it (the twist test after it pushes the ball
    15 mm along Y, where fingers 1 and 2 may lose it).

    +45° about Z (one VVV R_Z, about 1.6 s): while it runs the Goal folder shows it active on
    segment 1 with the bar part way; at the end succeeded, the segment struck through (its
    text still there) and the bar full.
    """
    _drawn(system, "goal_before")  # the page is up
    feedback: Latest[GoalFeedback] = Latest(GoalFeedback)
    sub = system.session.declare_subscriber(system.keys.state_goal, feedback)
    try:
        q = pin.Quaternion(pin.exp3(np.array([0.0, 0.0, math.radians(45.0)])))
        goal = GoalCommand(id="view-goal", orientation=[q.x, q.y, q.z, q.w], frame="relative")
        MessagePublisher(system.session, system.keys.cmd_goal).put(goal)

        def running() -> bool:
            text = system.browser.evaluate(PAGE_TEXT) or ""
            return "view-goal active: segment 1" in text and "VVV RZ +45.0°" in text

        wait_for(running, 20.0, "the running goal on the page", poll_s=0.1)
        bar = system.browser.evaluate(GOAL_BAR)
        system.browser.screenshot(system.tmp / "goal_active.png")
        print(f"goal bar while running: {bar}%")
        assert bar is not None and 0.0 <= bar < 100.0

        def ended() -> bool:
            text = system.browser.evaluate(PAGE_TEXT) or ""
            return any(f"view-goal {state}," in text for state in ("succeeded", "aborted"))

        wait_for(ended, 30.0, "the goal's end on the page", poll_s=0.2)
        end = feedback.get()
        assert end.state == "succeeded", end.reason
        assert "view-goal succeeded, 1 run" in system.browser.evaluate(PAGE_TEXT)
        assert "VVV RZ +45.0°" in system.browser.evaluate(PAGE_TEXT)
        assert system.browser.evaluate(GOAL_BAR) == 100.0
        system.browser.screenshot(system.tmp / "goal_done.png")
    finally:
        sub.undeclare()


def test_page_draws_the_hand_and_the_ball_follows_a_twist(system: ViewSystem) -> None:
    """Screenshot, T_Y +10 mm/s over Zenoh until 15 mm, screenshot: the ball moved as predicted."""
    t0 = time.monotonic()
    before = _drawn(system, "before")
    print(f"page drawn after {time.monotonic() - t0:.1f} s")
    before_G = np.array(system.estimate.get().position)
    palm, blue = hand_pixels(before)
    print(f"hand pixels: palm {palm}, blue {blue}; ball {magenta_mask(before).sum()}")
    assert blue > 60, "no pivot links drawn"

    twist = MessagePublisher(system.session, system.keys.cmd_twist)
    end = time.monotonic() + 6.0  # 1.5 s on an idle machine; a loaded one runs the sim slower
    while time.monotonic() < end and system.estimate.get().position[1] < before_G[1] + 0.015:
        twist.put(Twist(linear=[0.0, 0.01, 0.0], angular=[0.0, 0.0, 0.0]))
        time.sleep(0.02)
    twist.put(Twist.zero())
    time.sleep(0.5)  # the watchdog and the estimate settle; the page redraws
    after_G = np.array(system.estimate.get().position)
    t0 = time.monotonic()
    after = _drawn(system, "after")
    print(f"second screenshot after {time.monotonic() - t0:.1f} s")

    moved_mm = 1e3 * (after_G - before_G)
    assert moved_mm[1] > 10.0, f"the controller did not move the ball: {moved_mm} mm"
    predicted = projected_shift_px(before_G, after_G)
    drawn = top_px(magenta_mask(after)) - top_px(magenta_mask(before))
    print(f"estimate moved {moved_mm} mm: drawn {drawn} px, predicted {predicted} px")
    assert np.linalg.norm(drawn) > 5.0, f"the drawn ball did not move: {drawn} px"
    cos = drawn @ predicted / (np.linalg.norm(drawn) * np.linalg.norm(predicted))
    assert cos > 0.8, f"drawn shift {drawn} px is not along the predicted {predicted} px"
    ratio = np.linalg.norm(drawn) / np.linalg.norm(predicted)
    assert 0.5 < ratio < 1.5, f"drawn shift {drawn} px, predicted {predicted} px"

    status = system.status.get()
    assert status is not None and status.counters["frames"] > 10
    assert status.counters["clients"] >= 1
    assert status.detail.startswith(system.url)


def listening_addresses(port: int) -> set[str]:
    """Local addresses with a TCP socket listening on ``port`` (from /proc/net/tcp, tcp6)."""
    found: set[str] = set()
    for table, family in (("tcp", socket.AF_INET), ("tcp6", socket.AF_INET6)):
        path = Path("/proc/net") / table
        for line in path.read_text().splitlines()[1:] if path.exists() else []:
            fields = line.split()
            address_hex, port_hex = fields[1].split(":")
            if int(port_hex, 16) == port and fields[3] == "0A":  # 0A: LISTEN
                raw = bytes.fromhex(address_hex)
                words = b"".join(raw[i : i + 4][::-1] for i in range(0, len(raw), 4))
                found.add(socket.inet_ntop(family, words))
    return found


def test_page_binds_loopback_only_by_default(system: ViewSystem) -> None:
    """Viser alone binds every interface; `rollerctl view` without --host binds 127.0.0.1."""
    port = int(system.url.rsplit(":", 1)[1])
    assert listening_addresses(port) == {"127.0.0.1"}


def click_button(label: str) -> str:
    """JavaScript that clicks the page's button named ``label``; true if there is one."""
    return f"""(() => {{
      const b = [...document.querySelectorAll('button')].find(e => e.textContent === {label!r});
      if (b) b.click();
      return Boolean(b);
    }})()"""


def click_labelled(label: str) -> str:
    """JavaScript that clicks the input labelled ``label`` (a checkbox); true if there is one."""
    return f"""(() => {{
      const l = [...document.querySelectorAll('label')].find(e => e.textContent === {label!r});
      const input = l && document.getElementById(l.htmlFor);
      if (input) input.click();
      return Boolean(input);
    }})()"""


DRIVE_TICKED = """(() => {
  const l = [...document.querySelectorAll('label')].find(e => e.textContent === 'drive');
  return document.getElementById(l.htmlFor).checked;
})()"""


def quiet(latest: Latest, duration_s: float) -> bool:
    """Whether nothing arrives on ``latest`` for ``duration_s``."""
    before = latest.received
    time.sleep(duration_s)
    return latest.received == before


def test_panel_buttons_publish_mode_drive_and_stop(system: ViewSystem) -> None:
    """The panel: a configuration goes out on cmd/mode; drive streams, stop and closing stop.

    Runs last: it closes the browser's page.
    """
    modes: Latest[ModeCommand] = Latest(ModeCommand)
    twists: Latest[Twist] = Latest(Twist)
    subs = [
        system.session.declare_subscriber(system.keys.cmd_mode, modes),
        system.session.declare_subscriber(system.keys.cmd_twist, twists),
    ]
    try:
        wait_for(lambda: system.browser.evaluate(click_button("VVV")), 60.0, "the VVV button")
        assert modes.wait(5.0) is not None and modes.get().mode == "VVV"

        assert system.browser.evaluate(click_labelled("drive")), "no drive checkbox"
        wait_for(lambda: twists.received >= 10, 5.0, "twists while driving")
        start = twists.received
        time.sleep(1.0)
        rate_hz = twists.received - start
        print(f"drive: {rate_hz} twists/s")
        assert 10 <= rate_hz <= 30  # TWIST_RATE_HZ = 20, the controller's watchdog is 0.2 s

        assert system.browser.evaluate(click_button("stop")), "no stop button"
        time.sleep(0.5)
        stopped = twists.received
        assert quiet(twists, 0.5), "twists still sent after stop"
        assert twists.get() == Twist(linear=[0.0] * 3, angular=[0.0] * 3, stamp=twists.get().stamp)

        # Drive again, then the last browser tab goes away: the view stops by itself.
        unticked = lambda: system.browser.evaluate(DRIVE_TICKED) is False  # noqa: E731
        wait_for(unticked, 10.0, "the page showing drive off (a software-GL page lags)")
        assert system.browser.evaluate(click_labelled("drive"))
        wait_for(lambda: twists.received >= stopped + 10, 5.0, "twists while driving again")
        system.browser.call("Page.close")
        wait_for(lambda: quiet(twists, 0.5), 10.0, "the view stopping when the page closed")
        assert twists.get().linear == [0.0] * 3 and twists.get().angular == [0.0] * 3
    finally:
        for sub in subs:
            sub.undeclare()


@pytest.mark.parametrize(
    "argv",
    [
        ["--host", "192.0.2.1"],  # not an address of this machine: viser would retry forever
        ["--port", "70000"],
        ["--rate", "0"],
        ["--radius", "-0.03"],
        ["--connect", "tcp/192.0.2.1:7447"],  # the network rule: loopback only
    ],
)
def test_view_refuses_bad_arguments_in_one_line(
    argv: list[str], capsys: pytest.CaptureFixture[str]
) -> None:
    assert view.main(argv) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith("rollerctl view: error: ")


def test_a_failed_websocket_handshake_is_one_warning_line() -> None:
    """A connection closed before its handshake: websockets' error and traceback -> a warning."""
    try:
        raise EOFError("connection closed while reading HTTP request line")
    except EOFError:
        record = logging.getLogger("websockets.server").makeRecord(
            "websockets.server", logging.ERROR, __file__, 1, "opening handshake failed", (),
            sys.exc_info(),
        )  # fmt: skip
    assert view._handshake_in_one_line(record)
    assert record.levelno == logging.WARNING and record.exc_info is None
    assert logging.Formatter().format(record) == (
        "opening handshake failed: connection closed while reading HTTP request line"
    )


def test_goal_progress_remembers_the_segments_run() -> None:
    """The Goal folder's text from a sequence of state/goal: done struck, running bold."""
    progress = view.GoalProgress()
    assert progress.update(None)[0] == 0.0
    plan = ["→ VVH", "VVH centre → (+0.0, +0.0, +90.0) mm", "VVH RX +20.0°", "→ VVV"]

    def fb(done: int, state: str = "active", left_s: float = 4.0) -> GoalFeedback:
        rest = plan[done:]
        running = rest[0] if state == "active" else ""
        return GoalFeedback(
            id="g1", state=state, plan=rest, running=running, segments_done=done,
            time_left_s=left_s,
        )  # fmt: skip

    fraction, text = progress.update(fb(0, left_s=8.0))
    assert fraction == 0.0 and "segment 1" in text and "**→ VVH**" in text
    fraction, text = progress.update(fb(2, left_s=2.0))  # one segment ended unseen
    assert fraction == pytest.approx(0.75)
    assert "~~→ VVH~~, ~~…~~, **VVH RX +20.0°**, → VVV" in text
    fraction, _ = progress.update(fb(3, left_s=0.0))
    assert fraction == 0.99  # running late: not full until it succeeded
    fraction, text = progress.update(fb(4, "succeeded", 0.0))
    assert fraction == 1.0 and "succeeded**, 4 run" in text and "~~→ VVV~~" in text
    _, text = progress.update(GoalFeedback(id="g2", state="accepted"))
    assert "g2" in text and "~~" not in text  # a new goal starts a new history
