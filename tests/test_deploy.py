"""deploy/: systemd units, Zenoh configs (loopback default, LAN access control), install script.

The LAN access-control test runs the shipped ``hub-lan.json5`` (router, user/password
authentication, access control) on loopback, its endpoints replaced by free
``127.0.0.1`` ports: once with the operators on mutual TLS as shipped (certificates
generated in the test with ``cryptography``; skipped if it is not installed), once over plain
TCP (same users, same rules). Every session here has multicast scouting off (the shipped
files say so, and the test checks it).
"""

from __future__ import annotations

import datetime
import ipaddress
import json
import shutil
import socket
import subprocess
import sys
import threading
import time
from pathlib import Path

import pytest
import zenoh

from rollerctl.messages import Twist
from rollerctl.transport import DEFAULT_ENDPOINT, MessagePublisher, sender_of

ROOT = Path(__file__).resolve().parent.parent
DEPLOY = ROOT / "deploy"
ZENOH_CONFIGS = sorted((DEPLOY / "zenoh").glob("*.json5"))
UNITS = sorted((DEPLOY / "systemd").glob("*.service"))


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def _get(config: zenoh.Config, key: str):
    return json.loads(config.get_json(key))


@pytest.mark.parametrize("path", ZENOH_CONFIGS, ids=lambda p: p.name)
def test_every_shipped_zenoh_config_loads_without_multicast(path):
    """Each deploy/zenoh/*.json5 loads with zenoh.Config.from_file; multicast scouting off."""
    config = zenoh.Config.from_file(str(path))
    assert _get(config, "scouting/multicast/enabled") is False


@pytest.mark.parametrize("name", ["hub.json5", "peer.json5"])
def test_default_configs_are_loopback_only(name):
    """The default robot configs listen and connect on 127.0.0.1 only."""
    config = zenoh.Config.from_file(str(DEPLOY / "zenoh" / name))
    endpoints = _get(config, "listen/endpoints") + _get(config, "connect/endpoints")
    assert endpoints and all(e.startswith("tcp/127.0.0.1:") for e in endpoints)


@pytest.mark.parametrize("path", ZENOH_CONFIGS, ids=lambda p: p.name)
def test_shipped_configs_leave_7447_to_the_ros_router(path):
    """No shipped config takes Zenoh's 7447 (rmw_zenohd's default); the hub is 7457's."""
    config = zenoh.Config.from_file(str(path))
    endpoints = []
    for key in ("listen/endpoints", "connect/endpoints"):
        value = _get(config, key)  # a list, or per mode ({router: [...], peer: ...}) if unset
        endpoints += value if isinstance(value, list) else []
    assert not any(e.rsplit(":", 1)[-1] == "7447" for e in endpoints), endpoints
    if path.name in ("hub.json5", "hub-lan.json5"):
        assert DEFAULT_ENDPOINT in _get(config, "listen/endpoints")


def test_lan_config_enables_tls_and_default_deny_access_control():
    """hub-lan.json5: a TLS endpoint with mutual TLS, usrpwd, ACL with default deny."""
    config = zenoh.Config.from_file(str(DEPLOY / "zenoh" / "hub-lan.json5"))
    assert any(e.startswith("tls/") for e in _get(config, "listen/endpoints"))
    assert _get(config, "transport/link/tls/enable_mtls") is True
    assert _get(config, "access_control/enabled") is True
    assert _get(config, "access_control/default_permission") == "deny"


class _Collector:
    def __init__(self) -> None:
        self.lock = threading.Lock()
        self.payloads: list[bytes] = []
        self.keys: set[str] = set()

    def __call__(self, sample: zenoh.Sample) -> None:
        with self.lock:
            self.payloads.append(sample.payload.to_bytes())
            self.keys.add(str(sample.key_expr))

    def keys_seen(self, key: str) -> bool:
        with self.lock:
            return key in self.keys

    def count(self, payload: bytes) -> int:
        with self.lock:
            return self.payloads.count(payload)


def _make_certificates(directory: Path) -> None:
    """A CA, the robot's certificate (localhost/127.0.0.1) and an operator's, all PEM."""
    x509 = pytest.importorskip("cryptography.x509", reason="cryptography is not installed")
    from cryptography.hazmat.primitives import hashes, serialization
    from cryptography.hazmat.primitives.asymmetric import ec
    from cryptography.x509.oid import NameOID

    now = datetime.datetime.now(datetime.UTC)

    def name(cn: str) -> x509.Name:
        return x509.Name([x509.NameAttribute(NameOID.COMMON_NAME, cn)])

    def issue(cn, key, issuer, issuer_key, sans=None, ca=False):
        builder = (
            x509.CertificateBuilder()
            .subject_name(name(cn))
            .issuer_name(issuer)
            .public_key(key.public_key())
            .serial_number(x509.random_serial_number())
            .not_valid_before(now - datetime.timedelta(days=1))
            .not_valid_after(now + datetime.timedelta(days=1))
            .add_extension(x509.BasicConstraints(ca=ca, path_length=None), critical=True)
        )
        if sans:
            builder = builder.add_extension(x509.SubjectAlternativeName(sans), critical=False)
        return builder.sign(issuer_key, hashes.SHA256())

    def save(stem: str, key, cert) -> None:
        (directory / f"{stem}.pem").write_bytes(cert.public_bytes(serialization.Encoding.PEM))
        (directory / f"{stem}-key.pem").write_bytes(
            key.private_bytes(
                serialization.Encoding.PEM,
                serialization.PrivateFormat.PKCS8,
                serialization.NoEncryption(),
            )
        )

    ca_key = ec.generate_private_key(ec.SECP256R1())
    ca = issue("rollerctl-test-ca", ca_key, name("rollerctl-test-ca"), ca_key, ca=True)
    save("ca", ca_key, ca)
    robot_sans = [x509.DNSName("localhost"), x509.IPAddress(ipaddress.ip_address("127.0.0.1"))]
    for stem, sans in (("robot", robot_sans), ("operator", [x509.DNSName("operator-1")])):
        key = ec.generate_private_key(ec.SECP256R1())
        save(stem, key, issue(stem, key, ca.subject, ca_key, sans))


def _session(file: str, endpoint: str, user: str, password: str, **json5: str) -> zenoh.Session:
    config = zenoh.Config.from_file(str(DEPLOY / "zenoh" / file))
    config.insert_json5("connect/endpoints", json.dumps([endpoint]))
    config.insert_json5("transport/auth/usrpwd/user", json.dumps(user))
    config.insert_json5("transport/auth/usrpwd/password", json.dumps(password))
    for key, value in json5.items():
        config.insert_json5(key.replace("__", "/"), value)
    assert _get(config, "scouting/multicast/enabled") is False
    return zenoh.open(config)


@pytest.mark.parametrize("link", ["tcp", "tls"])
def test_lan_access_control_refuses_unauthorised_commands(tmp_path, link):
    """Only operators' cmd/* pass the LAN hub; an authenticated guest reads state, cmd dropped.

    ``tls``: the operators connect with mutual TLS (certificates generated here) as shipped;
    ``tcp``: the same users and rules over plain TCP loopback.
    """
    credentials = tmp_path / "zenoh-credentials.txt"
    credentials.write_text(
        "rollerctl-controller:pw-controller\nrollerctl-operator:pw-operator\n"
        "rollerctl-guest:pw-guest\nrollerctl-bridge:pw-bridge\n"
    )
    local = f"tcp/127.0.0.1:{_free_port()}"
    hub_config = zenoh.Config.from_file(str(DEPLOY / "zenoh" / "hub-lan.json5"))
    hub_config.insert_json5("transport/auth/usrpwd/dictionary_file", json.dumps(str(credentials)))
    remote, client_tls = local, {}
    if link == "tls":
        _make_certificates(tmp_path)
        port = _free_port()
        remote = f"tls/localhost:{port}"
        for key, stem in (
            ("root_ca_certificate", "ca"),
            ("listen_private_key", "robot-key"),
            ("listen_certificate", "robot"),
        ):
            hub_config.insert_json5(
                f"transport/link/tls/{key}", json.dumps(f"{tmp_path}/{stem}.pem")
            )
        client_tls = {
            f"transport__link__tls__{key}": json.dumps(f"{tmp_path}/{stem}.pem")
            for key, stem in (
                ("root_ca_certificate", "ca"),
                ("connect_private_key", "operator-key"),
                ("connect_certificate", "operator"),
            )
        }
        listen = [local, f"tls/127.0.0.1:{port}"]
    else:
        listen = [local]
    hub_config.insert_json5("listen/endpoints", json.dumps(listen))
    sessions: list[zenoh.Session] = []
    try:
        sessions.append(zenoh.open(hub_config))  # the hub (rollerctl hub: no keys)
        bridge = _session("bridge-lan.json5", local, "rollerctl-bridge", "pw-bridge")
        sessions.append(bridge)
        joints_at_bridge = _Collector()
        bridge.declare_subscriber("rollerctl/hand0/cmd/joints", joints_at_bridge)
        controller = _session("local-lan.json5", local, "rollerctl-controller", "pw-controller")
        sessions.append(controller)
        twists_at_controller = _Collector()
        controller.declare_subscriber("rollerctl/hand0/cmd/twist", twists_at_controller)
        operator = _session(
            "operator-lan.json5", remote, "rollerctl-operator", "pw-operator", **client_tls
        )
        guest = _session("operator-lan.json5", remote, "rollerctl-guest", "pw-guest", **client_tls)
        sessions += [operator, guest]
        with pytest.raises(zenoh.ZError):  # a wrong password does not even connect
            sessions.append(
                _session("operator-lan.json5", remote, "rollerctl-operator", "x", **client_tls)
            )
        if link == "tls":  # nor does a client without a certificate from the CA
            no_cert = {"transport__link__tls__enable_mtls": "false"}
            no_cert["transport__link__tls__root_ca_certificate"] = client_tls[
                "transport__link__tls__root_ca_certificate"
            ]
            with pytest.raises(zenoh.ZError):
                sessions.append(
                    _session(
                        "operator-lan.json5", remote, "rollerctl-operator", "pw-operator", **no_cert
                    )
                )
        state_at_guest = _Collector()
        guest.declare_subscriber("rollerctl/hand0/state/joints", state_at_guest)

        def round_trip() -> bool:
            controller.put("rollerctl/hand0/cmd/joints", b"controller")
            operator.put("rollerctl/hand0/cmd/twist", b"operator")
            bridge.put("rollerctl/hand0/state/joints", b"state")
            return (
                joints_at_bridge.count(b"controller") > 0
                and twists_at_controller.count(b"operator") > 0
                and state_at_guest.count(b"state") > 0
            )

        deadline = time.monotonic() + 10.0
        while not round_trip():
            assert time.monotonic() < deadline, "authorised traffic never flowed"
            time.sleep(0.05)
        for _ in range(20):
            guest.put("rollerctl/hand0/cmd/joints", b"guest")
            guest.put("rollerctl/hand0/cmd/twist", b"guest")
            round_trip()
            time.sleep(0.01)
        time.sleep(0.3)
        assert joints_at_bridge.count(b"controller") >= 20
        assert twists_at_controller.count(b"operator") >= 20
        assert joints_at_bridge.count(b"guest") == 0
        assert twists_at_controller.count(b"guest") == 0
    finally:
        for session in reversed(sessions):
            session.close()


P = "rollerctl/hand0"
#: What each role of hub-lan.json5 may put and which liveliness tokens it may hold.
ROLES: dict[str, tuple[set[str], set[str]]] = {
    "guest": (set(), set()),  # any authenticated user: an observer
    "operator": ({"cmd/twist", "cmd/mode", "cmd/grasp", "cmd/goal", "cmd/goal_cancel"}, set()),
    "planner": ({"cmd/twist", "cmd/mode", "state/goal", "status/planner"}, {"planner"}),
    "controller": (
        {"cmd/joints", "state/object", "state/grasp", "status/controller"},
        {"controller"},
    ),
    "bridge": ({"state/joints", "status/bridge"}, {"bridge"}),
    "sim": ({"state/joints", "sim/object", "status/sim"}, {"sim"}),
}
PUT_KEYS = (
    "cmd/twist",
    "cmd/mode",
    "cmd/grasp",
    "cmd/goal",
    "cmd/goal_cancel",
    "cmd/joints",
    "state/joints",
    "state/object",
    "state/grasp",
    "sim/object",
    "state/object_measured",
    "status/controller",
    "status/bridge",
    "status/sim",
    "status/planner",
    "state/goal",
    "status/guest",
)
TOKENS = ("controller", "bridge", "sim", "planner", "operator", "guest")


class _Tokens:
    """Liveliness events seen by a subscriber: the set of tokens up now."""

    def __init__(self) -> None:
        self.lock = threading.Lock()
        self.up: set[str] = set()
        self.ever: set[str] = set()

    def __call__(self, sample: zenoh.Sample) -> None:
        key = str(sample.key_expr)
        with self.lock:
            if sample.kind == zenoh.SampleKind.PUT:
                self.up.add(key)
                self.ever.add(key)
            else:
                self.up.discard(key)


def test_lan_access_control_gives_each_role_exactly_its_keys_and_tokens(tmp_path):
    """hub-lan.json5 on loopback: every role against every key and token it may, may not use.

    Roles are the usrpwd users of the shipped rules, each a client of the hub (as the
    robot's processes are, through local-lan.json5): observer (any user), operator,
    controller, bridge, sim. Each puts on every protocol key and declares every component's
    token; a witness (an observer) sees exactly the allowed ones; every role receives an
    allowed put and sees an allowed token (it may subscribe, keys and liveliness).
    """
    users = {role: f"rollerctl-{role}" for role in ROLES}
    users["witness"] = "rollerctl-witness"
    credentials = tmp_path / "zenoh-credentials.txt"
    credentials.write_text("".join(f"{u}:pw-{r}\n" for r, u in users.items()))
    local = f"tcp/127.0.0.1:{_free_port()}"
    hub_config = zenoh.Config.from_file(str(DEPLOY / "zenoh" / "hub-lan.json5"))
    hub_config.insert_json5("transport/auth/usrpwd/dictionary_file", json.dumps(str(credentials)))
    hub_config.insert_json5("listen/endpoints", json.dumps([local]))
    sessions: list[zenoh.Session] = []
    try:
        sessions.append(zenoh.open(hub_config))
        clients = {
            role: _session("local-lan.json5", local, user, f"pw-{role}")
            for role, user in users.items()
        }
        sessions += clients.values()
        witness = clients["witness"]
        samples, tokens = _Collector(), _Tokens()
        witness.declare_subscriber(f"{P}/**", samples)
        witness.liveliness().declare_subscriber(f"{P}/alive/*", tokens, history=True)
        received = {role: _Collector() for role in ROLES}
        seen_tokens = {role: _Tokens() for role in ROLES}
        for role, session in clients.items():
            if role in ROLES:
                session.declare_subscriber(f"{P}/state/**", received[role])
                session.liveliness().declare_subscriber(
                    f"{P}/alive/*", seen_tokens[role], history=True
                )
        held = [
            clients[role].liveliness().declare_token(f"{P}/alive/{component}")
            for role in ROLES
            for component in TOKENS
        ]
        allowed = {(role, key) for role, (keys, _) in ROLES.items() for key in keys}

        def put_all() -> None:
            for role in ROLES:
                for key in PUT_KEYS:
                    clients[role].put(f"{P}/{key}", f"{role}|{key}".encode())

        deadline = time.monotonic() + 10.0
        while not all(samples.count(f"{r}|{k}".encode()) for r, k in allowed):
            assert time.monotonic() < deadline, "allowed puts never reached the witness"
            put_all()
            time.sleep(0.05)
        put_all()
        time.sleep(0.5)
        for role in ROLES:
            for key in PUT_KEYS:
                n = samples.count(f"{role}|{key}".encode())
                if (role, key) in allowed:
                    assert n > 0, f"{role} may put {key}"
                else:
                    assert n == 0, f"{role} put {key} though it may not"
        with tokens.lock:
            ever = set(tokens.ever)
        expected = {f"{P}/alive/{c}" for _, (_, comps) in ROLES.items() for c in comps}
        assert ever == expected, f"tokens seen {sorted(ever)}, allowed {sorted(expected)}"
        for role in ROLES:  # every role may subscribe: keys and liveliness
            assert received[role].count(b"bridge|state/joints") > 0, f"{role} cannot subscribe"
            with seen_tokens[role].lock:
                assert f"{P}/alive/sim" in seen_tokens[role].up, f"{role} sees no tokens"
        # the owner of cmd/joints is identified through the hub (source info is routed)
        senders: list[str] = []
        witness.declare_subscriber(
            f"{P}/cmd/joints", lambda sample: senders.append(sender_of(sample))
        )
        MessagePublisher(clients["controller"], f"{P}/cmd/joints").put(Twist.zero())
        deadline = time.monotonic() + 5.0
        while not senders and time.monotonic() < deadline:
            time.sleep(0.01)
        assert senders == [str(clients["controller"].info.zid())]
        for token in held:
            token.undeclare()
    finally:
        for session in reversed(sessions):
            session.close()


def test_systemd_units_pass_systemd_analyze_verify(tmp_path):
    """`systemd-analyze verify` accepts every unit with no warning about it."""
    analyze = shutil.which("systemd-analyze")
    if analyze is None:
        pytest.skip("systemd-analyze is not installed on this machine")
    true = shutil.which("true")
    assert true is not None
    for unit in UNITS:  # the venv does not exist here: point ExecStart at an executable
        text = unit.read_text().replace("/opt/rollerctl/venv/bin/rollerctl", true)
        (tmp_path / unit.name).write_text(text)
    result = subprocess.run(
        [analyze, "verify", *(str(tmp_path / u.name) for u in UNITS)],
        capture_output=True,
        text=True,
        timeout=60,
    )
    output = result.stdout + result.stderr
    assert result.returncode == 0, output
    assert not [line for line in output.splitlines() if "rollerctl-" in line], output


@pytest.mark.parametrize("unit", UNITS, ids=lambda p: p.name)
def test_units_have_the_required_service_settings(unit):
    """Type=notify, a watchdog, restart on failure, a dedicated user and the sandbox."""
    lines = {line.strip() for line in unit.read_text().splitlines()}
    for required in (
        "Type=notify",
        "Restart=on-failure",
        "User=rollerctl",
        "NoNewPrivileges=yes",
        "ProtectSystem=strict",
    ):
        assert required in lines, f"{unit.name}: {required}"
    assert any(line.startswith("WatchdogSec=") for line in lines)
    assert any(line.startswith("#CPUSchedulingPolicy=fifo") for line in lines)


def test_bridge_unit_can_reach_the_serial_ports():
    """The bridge runs in dialout and may open ttyUSB/ttyACM devices."""
    text = (DEPLOY / "systemd" / "rollerctl-bridge.service").read_text()
    assert "SupplementaryGroups=dialout" in text
    assert "DeviceAllow=char-ttyUSB rw" in text and "DeviceAllow=char-ttyACM rw" in text


def test_install_script_stages_files_and_keeps_edited_configs(tmp_path):
    """install.sh --root installs units, rule and configs; a second run keeps edited configs.

    ``--no-venv``: the files only; tests/test_package.py installs the wheel for real.
    """
    stage = tmp_path / "stage"
    run = lambda: subprocess.run(  # noqa: E731
        ["bash", str(DEPLOY / "install.sh"), "--root", str(stage), "--no-venv"],
        capture_output=True,
        text=True,
        timeout=120,
    )
    first = run()
    assert first.returncode == 0, first.stderr
    for path in (
        "etc/systemd/system/rollerctl-bridge.service",
        "etc/systemd/system/rollerctl-controller.service",
        "etc/systemd/system/rollerctl-sim.service",
        "etc/udev/rules.d/99-rollerctl.rules",
        "etc/rollerctl/bridge.toml",
        "etc/systemd/system/rollerctl-hub.service",
        "etc/rollerctl/zenoh/bridge.json5",
        "etc/rollerctl/zenoh/sim.json5",
        "etc/rollerctl/zenoh/planner.json5",
        "etc/rollerctl/zenoh/controller.json5",
        "etc/rollerctl/zenoh/peer.json5",
        "opt/rollerctl/docs/deploy.md",
    ):
        assert (stage / path).exists(), path
    edited = stage / "etc/rollerctl/bridge.toml"
    edited.write_text(edited.read_text() + "\n# site calibration\n")
    second = run()
    assert second.returncode == 0, second.stderr
    assert edited.read_text().endswith("# site calibration\n")
    assert (stage / "etc/rollerctl/bridge.toml.new").exists()


def test_udev_rule_names_the_ports_of_the_example_config():
    """The udev symlinks are the ports in bridge.toml, and the FTDI latency timer is set."""
    rule = (DEPLOY / "99-rollerctl.rules").read_text()
    config = (DEPLOY / "bridge.toml").read_text()
    for name in ("rollerctl-dxl", "rollerctl-mcu"):
        assert f'SYMLINK+="{name}"' in rule
        assert f'"/dev/{name}"' in config
    assert 'ATTR{latency_timer}="1"' in rule


def _config_file(path: Path, shipped: str, **json5: str) -> Path:
    """A shipped Zenoh config with some keys replaced (``a__b`` = ``a/b``), written to ``path``."""
    config = zenoh.Config.from_file(str(DEPLOY / "zenoh" / shipped))
    for key, value in json5.items():
        config.insert_json5(key.replace("__", "/"), value)
    path.write_text(str(config))
    return path


def test_the_lan_hub_is_its_own_process_and_the_hand_runs_through_its_rules(tmp_path):
    """`rollerctl hub` (hub-lan.json5) and a `rollerctl controller` client, as processes.

    The hub holds no keys, so every process of the hand is a client bound by its role's
    rules, the bridge and the sim included (a hub that were the bridge's own session would
    not be). A hardware client (user rollerctl-sim) publishes state/joints and holds
    alive/sim; the controller's every publication reaches an observer, the sim's cmd/joints
    does not, and the controller follows the sim's session.
    """
    from rollerctl.configurations import nominal_grasp
    from rollerctl.messages import JointState
    from rollerctl.params import JOINT_NAMES

    roles = ("controller", "sim", "witness")
    credentials = tmp_path / "zenoh-credentials.txt"
    credentials.write_text("".join(f"rollerctl-{r}:pw-{r}\n" for r in roles))
    local = f"tcp/127.0.0.1:{_free_port()}"
    hub_file = _config_file(
        tmp_path / "hub.json5",
        "hub-lan.json5",
        listen__endpoints=json.dumps([local]),
        transport__auth__usrpwd__dictionary_file=json.dumps(str(credentials)),
    )
    controller_file = _config_file(
        tmp_path / "controller.json5",
        "local-lan.json5",
        connect__endpoints=json.dumps([local]),
        transport__auth__usrpwd__password=json.dumps("pw-controller"),
    )
    rollerctl = [sys.executable, "-m", "rollerctl.cli"]
    logs = {name: open(tmp_path / f"{name}.log", "w") for name in ("hub", "controller")}
    procs = {
        "hub": subprocess.Popen(
            [*rollerctl, "hub", "--zenoh-config", str(hub_file)],
            stdout=logs["hub"],
            stderr=subprocess.STDOUT,
        )
    }
    sessions: list[zenoh.Session] = []
    try:
        deadline = time.monotonic() + 20.0
        while True:
            try:
                sim = _session("sim-lan.json5", local, "rollerctl-sim", "pw-sim")
                break
            except zenoh.ZError:
                assert time.monotonic() < deadline, (tmp_path / "hub.log").read_text()
                time.sleep(0.2)
        sessions.append(sim)
        witness = _session("local-lan.json5", local, "rollerctl-witness", "pw-witness")
        sessions.append(witness)
        samples = _Collector()
        witness.declare_subscriber(f"{P}/**", samples)
        tokens = _Tokens()
        witness.liveliness().declare_subscriber(f"{P}/alive/*", tokens, history=True)
        token = sim.liveliness().declare_token(f"{P}/alive/sim")
        state = MessagePublisher(sim, f"{P}/state/joints")
        q = nominal_grasp("VVV").q_by_name
        stop = threading.Event()

        def publish_state() -> None:
            while not stop.wait(0.005):
                state.put(
                    JointState(
                        name=list(JOINT_NAMES),
                        position=[q[n] for n in JOINT_NAMES],
                        velocity=[0.0] * 9,
                        effort=[0.0] * 9,
                    )
                )
                sim.put(f"{P}/cmd/joints", b"sim|cmd/joints")

        publisher = threading.Thread(target=publish_state, daemon=True)
        publisher.start()
        procs["controller"] = subprocess.Popen(
            [*rollerctl, "controller", "--zenoh-config", str(controller_file)],
            stdout=logs["controller"],
            stderr=subprocess.STDOUT,
        )
        wanted = ("cmd/joints", "state/object", "state/grasp", "status/controller")
        deadline = time.monotonic() + 30.0
        while not all(samples.keys_seen(f"{P}/{k}") for k in wanted):
            assert procs["controller"].poll() is None, (tmp_path / "controller.log").read_text()
            assert time.monotonic() < deadline, f"seen {sorted(samples.keys)}"
            time.sleep(0.1)
        stop.set()
        publisher.join(1.0)
        token.undeclare()
        assert samples.count(b"sim|cmd/joints") == 0  # the sim's row binds the sim
        with tokens.lock:
            assert f"{P}/alive/controller" in tokens.ever
    finally:
        stop_all = [p for p in procs.values() if p.poll() is None]
        for proc in stop_all:
            proc.terminate()
        for proc in stop_all:
            proc.wait(timeout=10.0)
        for session in reversed(sessions):
            session.close()
        for log in logs.values():
            log.close()
    log = (tmp_path / "controller.log").read_text()
    assert "owner of state/joints none -> " in log
    assert procs["hub"].returncode == 0


def test_lan_install_makes_every_process_of_the_hand_a_client_with_its_role(tmp_path):
    """install.sh --lan: the hub unit runs the router; bridge, sim, controller are its clients.

    Each unit names its role's file, and that file is a client config carrying the role's
    user, so the hub's access control binds every process of the hand (none is the router).
    """
    stage = tmp_path / "stage"
    result = subprocess.run(
        ["bash", str(DEPLOY / "install.sh"), "--lan", "--root", str(stage), "--no-venv"],
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert result.returncode == 0, result.stderr
    units = stage / "etc/systemd/system"
    zenoh_dir = stage / "etc/rollerctl/zenoh"
    expected = {"hub": "router", "bridge": "bridge", "sim": "sim", "controller": "controller"}
    for unit, file in expected.items():
        text = (units / f"rollerctl-{unit}.service").read_text()
        assert f"rollerctl {unit} " in text and f"/zenoh/{file}.json5" in text, unit
    router = zenoh.Config.from_file(str(zenoh_dir / "router.json5"))
    assert _get(router, "mode") == "router"
    assert _get(router, "access_control/enabled") is True
    for role in ("bridge", "sim", "controller"):
        config = zenoh.Config.from_file(str(zenoh_dir / f"{role}.json5"))
        assert _get(config, "mode") == "client", role
        assert _get(config, "transport/auth/usrpwd/user") == f"rollerctl-{role}", role


def test_the_routers_own_session_crosses_no_rule(tmp_path):
    """Why the hub is a process of its own: the router's session puts what no role may.

    ``rollerctl-hub`` has no row in hub-lan.json5, yet its own ``cmd/joints`` and
    ``alive/controller`` token reach an observer: a bridge or sim that were the hub would be
    bound by nothing.
    """
    credentials = tmp_path / "zenoh-credentials.txt"
    credentials.write_text("rollerctl-witness:pw-witness\n")
    local = f"tcp/127.0.0.1:{_free_port()}"
    hub_config = zenoh.Config.from_file(str(DEPLOY / "zenoh" / "hub-lan.json5"))
    hub_config.insert_json5("transport/auth/usrpwd/dictionary_file", json.dumps(str(credentials)))
    hub_config.insert_json5("listen/endpoints", json.dumps([local]))
    with zenoh.open(hub_config) as hub:
        witness = _session("local-lan.json5", local, "rollerctl-witness", "pw-witness")
        try:
            samples, tokens = _Collector(), _Tokens()
            witness.declare_subscriber(f"{P}/**", samples)
            witness.liveliness().declare_subscriber(f"{P}/alive/*", tokens, history=True)
            token = hub.liveliness().declare_token(f"{P}/alive/controller")
            deadline = time.monotonic() + 5.0
            while not samples.count(b"hub") and time.monotonic() < deadline:
                hub.put(f"{P}/cmd/joints", b"hub")
                time.sleep(0.05)
            time.sleep(0.2)
            with tokens.lock:
                seen = set(tokens.ever)
            token.undeclare()
        finally:
            witness.close()
    assert samples.count(b"hub") > 0
    assert f"{P}/alive/controller" in seen
