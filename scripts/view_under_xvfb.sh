#!/usr/bin/env bash
# Runs the live viewer in a real window on a virtual display (Xvfb, Mesa's llvmpipe OpenGL),
# takes a screenshot after SHOT seconds and closes the window after SECONDS; the viewer prints
# its frame rate when it closes. Installs what it needs with apt (Debian: xvfb,
# libgl1-mesa-dri, mesa-utils, imagemagick, mesa-vulkan-drivers, libvulkan1). Not part of CI: for screenshots and the frame
# rate of the 3D view on a machine without a desktop.
#
#   bash scripts/view_under_xvfb.sh [OUT_DIR] [SECONDS] [SHOT] [-- extra sandhom view args]
set -euo pipefail
cd "$(dirname "$0")/.."
OUT="${1:-out/view}"
SECONDS_TOTAL="${2:-60}"
SHOT="${3:-45}"
shift $(( $# < 3 ? $# : 3 ))
[[ "${1:-}" == "--" ]] && shift

need=()
command -v Xvfb >/dev/null || need+=(xvfb)
command -v import >/dev/null || need+=(imagemagick)
command -v glxinfo >/dev/null || need+=(mesa-utils)
dpkg -s libgl1-mesa-dri >/dev/null 2>&1 || need+=(libgl1-mesa-dri)
# Vulkan on the CPU (lavapipe): the Rerun viewer that --rerun spawns needs it (llvmpipe's
# OpenGL cannot render to R32Float).
dpkg -s mesa-vulkan-drivers >/dev/null 2>&1 || need+=(mesa-vulkan-drivers)
dpkg -s libvulkan1 >/dev/null 2>&1 || need+=(libvulkan1)
if ((${#need[@]})); then
  echo "view_under_xvfb: installing ${need[*]}"
  DEBIAN_FRONTEND=noninteractive apt-get install -y -qq "${need[@]}" >/dev/null \
    || { apt-get update -qq && DEBIAN_FRONTEND=noninteractive apt-get install -y -qq "${need[@]}" >/dev/null; }
fi

cargo build --release --quiet
mkdir -p "$OUT"
DISPLAY_NUM=:77
Xvfb "$DISPLAY_NUM" -screen 0 1600x1000x24 >/dev/null 2>&1 &
XVFB=$!
trap 'kill $XVFB 2>/dev/null || true' EXIT
sleep 1
export DISPLAY="$DISPLAY_NUM"
echo "view_under_xvfb: $(glxinfo -B 2>/dev/null | grep -m1 'OpenGL renderer' || echo 'no glxinfo')"
./target/release/sandhom view ${VIEW_RUN---run} --exit-after "$SECONDS_TOTAL" "$@" 2> "$OUT/view_stderr.txt" &
VIEW=$!
sleep "$SHOT"
import -window root "$OUT/screenshot.png"
echo "view_under_xvfb: screenshot $OUT/screenshot.png"
wait $VIEW
cat "$OUT/view_stderr.txt"
