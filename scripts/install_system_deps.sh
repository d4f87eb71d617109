#!/usr/bin/env bash
# Install the Debian packages headless MuJoCo rendering needs (EGL + OSMesa via Mesa) and the
# FFmpeg shared libraries that torchcodec (LeRobot's default video decoder) loads, and the
# Chromium that the web UI's browser test runs. With --demo, only what `make demo` needs (no
# Chromium). Skips apt entirely when everything is already present.
set -eu
pkgs="libegl1 libgl1 libgl1-mesa-dri libglx-mesa0 libosmesa6"
pkgs="$pkgs libavcodec59 libavformat59 libavutil57 libswscale6 libswresample4 libavdevice59 libavfilter8"
[ "${1:-}" = "--demo" ] || pkgs="$pkgs chromium"
missing=""
for p in $pkgs; do
  dpkg -s "$p" >/dev/null 2>&1 || missing="$missing $p"
done
[ -z "$missing" ] && exit 0
if ! command -v apt-get >/dev/null 2>&1; then
  echo "warning: missing system packages:$missing (no apt-get here; install them by hand)" >&2
  exit 0
fi
sudo=""
[ "$(id -u)" -ne 0 ] && sudo="sudo"
echo "installing system packages:$missing"
$sudo apt-get update -qq
DEBIAN_FRONTEND=noninteractive $sudo apt-get install -y -qq --no-install-recommends $missing
