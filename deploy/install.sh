#!/usr/bin/env bash
# Install rollerctl as systemd services on the robot computer (run as root from the repo).
#
#   sudo deploy/install.sh                 # user, venv, configs, udev rule, units (enabled)
#   sudo deploy/install.sh --lan           # the same, Zenoh hub from hub-lan.json5 (TLS+ACL)
#   deploy/install.sh --root /tmp/stage    # files only, into a staging root (no root needed)
#
# Never overwrites an existing /etc/rollerctl/bridge.toml or zenoh config (it writes
# *.new beside them). See docs/deploy.md.
set -euo pipefail

REPO="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
ROOT=""
LAN=0
SERVICE_USER=rollerctl
while [[ $# -gt 0 ]]; do
  case "$1" in
    --root) ROOT="$2"; shift 2 ;;
    --lan) LAN=1; shift ;;
    -h|--help) sed -n '2,10p' "$0"; exit 0 ;;
    *) echo "install.sh: unknown option $1" >&2; exit 2 ;;
  esac
done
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

say "source and venv in $OPT"
install -d -m 0755 "$OPT"
rm -rf "$OPT/src"
mkdir -p "$OPT/src"
(cd "$REPO" && tar --exclude=.git --exclude=.venv --exclude='*.pyc' -cf - .) | tar -C "$OPT/src" -xf -
if [[ $STAGED -eq 0 ]]; then
  python3 -m venv "$OPT/venv"
  "$OPT/venv/bin/pip" install --upgrade pip >/dev/null
  "$OPT/venv/bin/pip" install "$OPT/src[ros]"  # ros: rollerctl ros / record (docs/ros2.md)
fi

say "configuration in $ETC"
install -d -m 0750 "$ETC" "$ETC/zenoh"
install_config "$REPO/deploy/bridge.toml" "$ETC/bridge.toml"
if [[ $LAN -eq 1 ]]; then
  install_config "$REPO/deploy/zenoh/hub-lan.json5" "$ETC/zenoh/hub.json5"
  install_config "$REPO/deploy/zenoh/local-lan.json5" "$ETC/zenoh/peer.json5"
  say "LAN: put the TLS files in $ETC/tls and the credentials in $ETC/zenoh-credentials.txt"
else
  install_config "$REPO/deploy/zenoh/hub.json5" "$ETC/zenoh/hub.json5"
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
  say "done: systemctl start rollerctl-bridge rollerctl-controller; journalctl -fu rollerctl-bridge"
else
  say "staged into $ROOT (no user, venv, udev or systemctl changes)"
fi
