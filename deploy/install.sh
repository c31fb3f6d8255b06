#!/usr/bin/env bash
# Install rollerctl as systemd services on the robot computer (run as root from the repo).
#
#   sudo deploy/install.sh                 # user, venv + wheel, configs, udev rule, units (enabled)
#   sudo deploy/install.sh --lan           # the same, plus rollerctl-hub (hub-lan.json5: TLS+ACL)
#   sudo deploy/install.sh --sim           # also the sim extra (PyBullet), for rollerctl-sim
#   deploy/install.sh --wheel dist/rollerctl-*.whl   # install this wheel (default: build one)
#   deploy/install.sh --root /tmp/stage    # into a staging root: no user, udev or systemctl
#   deploy/install.sh --root /tmp/stage --no-venv    # files only
#
# The package goes in as a wheel (built from the repo with pip unless --wheel is given) into
# the venv /opt/rollerctl/venv, with the hw and ros extras (and sim with --sim). Never overwrites an
# existing /etc/rollerctl/bridge.toml or zenoh config (it writes *.new beside them).
# See docs/deploy.md.
set -euo pipefail

REPO="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
ROOT=""
LAN=0
VENV=1
EXTRAS=hw,ros  # ros: rollerctl ros / record (docs/ros2.md)
WHEEL=""
SERVICE_USER=rollerctl
while [[ $# -gt 0 ]]; do
  case "$1" in
    --root) ROOT="$2"; shift 2 ;;
    --lan) LAN=1; shift ;;
    --sim) EXTRAS=hw,ros,sim; shift ;;
    --wheel) WHEEL="$2"; shift 2 ;;
    --no-venv) VENV=0; shift ;;
    -h|--help) sed -n '2,14p' "$0"; exit 0 ;;
    *) echo "install.sh: unknown option $1" >&2; exit 2 ;;
  esac
done
if [[ -n "$WHEEL" && ! -f "$WHEEL" ]]; then
  echo "install.sh: no wheel at $WHEEL" >&2
  exit 2
fi
STAGED=0
[[ -n "$ROOT" ]] && STAGED=1
if [[ $STAGED -eq 0 && $EUID -ne 0 ]]; then
  echo "install.sh: run as root (or use --root DIR to stage the files)" >&2
  exit 1
fi

OPT="$ROOT/opt/rollerctl"
ETC="$ROOT/etc/rollerctl"
UNITS="$ROOT/etc/systemd/system"
RULES="$ROOT/etc/udev/rules.d"

say() { echo "==> $*"; }

# install FILE DEST [MODE]: copy, but keep an existing DEST (write DEST.new instead)
install_config() {
  local src="$1" dest="$2" mode="${3:-0640}"
  if [[ -e "$dest" ]] && ! cmp -s "$src" "$dest"; then
    install -m "$mode" "$src" "$dest.new"
    say "kept $dest (new version in $dest.new)"
  else
    install -m "$mode" "$src" "$dest"
  fi
}

if [[ $STAGED -eq 0 ]]; then
  say "service user $SERVICE_USER (system, no login, in dialout)"
  if ! id "$SERVICE_USER" >/dev/null 2>&1; then
    useradd --system --no-create-home --home-dir /opt/rollerctl --shell /usr/sbin/nologin \
      --user-group "$SERVICE_USER"
  fi
  usermod -a -G dialout "$SERVICE_USER"
fi

say "docs in $OPT/docs"
install -d -m 0755 "$OPT" "$OPT/docs" "$OPT/wheels"
install -m 0644 "$REPO"/docs/*.md "$REPO/LICENSE" "$OPT/docs/"

if [[ $VENV -eq 1 ]]; then
  if [[ -z "$WHEEL" ]]; then
    say "building the wheel"
    rm -f "$OPT"/wheels/rollerctl-*.whl
    python3 -m pip wheel --quiet --no-deps --wheel-dir "$OPT/wheels" "$REPO"
  else
    install -m 0644 "$WHEEL" "$OPT/wheels/"
  fi
  WHEEL_FILE="$(ls -t "$OPT"/wheels/rollerctl-*.whl | head -n 1)"
  say "venv $OPT/venv with $(basename "$WHEEL_FILE") [$EXTRAS]"
  python3 -m venv "$OPT/venv"
  "$OPT/venv/bin/pip" install --quiet --upgrade pip
  "$OPT/venv/bin/pip" install --quiet "$WHEEL_FILE[$EXTRAS]"
  "$OPT/venv/bin/rollerctl" --version
fi

say "configuration in $ETC"
install -d -m 0750 "$ETC" "$ETC/zenoh"
install_config "$REPO/deploy/bridge.toml" "$ETC/bridge.toml"
# one file per role (the units name them): bridge.json5, sim.json5, planner.json5,
# controller.json5, and
# peer.json5 for the CLI tools; router.json5 for rollerctl-hub (LAN only)
if [[ $LAN -eq 1 ]]; then
  install_config "$REPO/deploy/zenoh/hub-lan.json5" "$ETC/zenoh/router.json5"
  install_config "$REPO/deploy/zenoh/bridge-lan.json5" "$ETC/zenoh/bridge.json5"
  install_config "$REPO/deploy/zenoh/sim-lan.json5" "$ETC/zenoh/sim.json5"
  install_config "$REPO/deploy/zenoh/planner-lan.json5" "$ETC/zenoh/planner.json5"
  install_config "$REPO/deploy/zenoh/local-lan.json5" "$ETC/zenoh/controller.json5"
  install_config "$REPO/deploy/zenoh/local-lan.json5" "$ETC/zenoh/peer.json5"
  say "LAN: put the TLS files in $ETC/tls and the credentials in $ETC/zenoh-credentials.txt"
else
  install_config "$REPO/deploy/zenoh/hub.json5" "$ETC/zenoh/bridge.json5"
  install_config "$REPO/deploy/zenoh/hub.json5" "$ETC/zenoh/sim.json5"
  install_config "$REPO/deploy/zenoh/peer.json5" "$ETC/zenoh/planner.json5"
  install_config "$REPO/deploy/zenoh/peer.json5" "$ETC/zenoh/controller.json5"
  install_config "$REPO/deploy/zenoh/peer.json5" "$ETC/zenoh/peer.json5"
fi

say "udev rule and systemd units"
install -d -m 0755 "$RULES" "$UNITS"
install -m 0644 "$REPO/deploy/99-rollerctl.rules" "$RULES/99-rollerctl.rules"
for unit in "$REPO"/deploy/systemd/*.service; do
  install -m 0644 "$unit" "$UNITS/$(basename "$unit")"
done

if [[ $STAGED -eq 0 ]]; then
  chown -R root:"$SERVICE_USER" "$ETC"
  udevadm control --reload-rules && udevadm trigger --subsystem-match=tty || true
  systemctl daemon-reload
  systemctl enable rollerctl-bridge.service rollerctl-controller.service
  if [[ $LAN -eq 1 ]]; then systemctl enable rollerctl-hub.service; fi
  say "done: systemctl start rollerctl-bridge rollerctl-controller; journalctl -fu rollerctl-bridge"
else
  say "staged into $ROOT (no user, udev or systemctl changes)"
fi
