#!/usr/bin/env bash
# Window test: runs the release binary in a real window under Xvfb (Mesa's
# lavapipe software Vulkan) on the default 45° wedge drop, saves a screenshot
# once simulated time passes 0.2 s (after impact), then checks the PNG: the
# particle area shows several colour-map colours and the side panel is there.
#
# Usage: .ci/window_test.sh            (from anywhere; needs root or sudo for apt-get
#                                        if xvfb-run or lavapipe is missing)
# Env:   SCREENSHOT_AT (default 0.2), CARGO_TARGET_DIR (default ./target)
set -euo pipefail

cd "$(dirname "$0")/.."
target_dir="${CARGO_TARGET_DIR:-target}"
at="${SCREENSHOT_AT:-0.2}"

need_packages=()
command -v xvfb-run >/dev/null 2>&1 || need_packages+=(xvfb)
ls /usr/share/vulkan/icd.d/lvp_icd*.json >/dev/null 2>&1 || need_packages+=(mesa-vulkan-drivers)
if ((${#need_packages[@]})); then
    echo "installing ${need_packages[*]}"
    sudo_cmd=()
    [[ $(id -u) -ne 0 ]] && sudo_cmd=(sudo)
    "${sudo_cmd[@]}" apt-get update -q
    DEBIAN_FRONTEND=noninteractive "${sudo_cmd[@]}" apt-get install -y -q --no-install-recommends \
        "${need_packages[@]}"
fi

cargo build --release --bin mps-lab

artifacts="$target_dir/ci-artifacts"
mkdir -p "$artifacts"
shot="$artifacts/sandbox.png"
rm -f "$shot"

# The whole run is bounded: a hung window must fail the job, not stall it.
timeout 600 xvfb-run -a -s "-screen 0 1280x800x24" \
    "$target_dir/release/mps-lab" \
    --screenshot "$shot" --screenshot-at "$at" --exit-after-screenshot --stats \
    2>&1 | tee "$artifacts/window.log"

if [[ ! -s "$shot" ]]; then
    echo "error: no screenshot at $shot" >&2
    exit 1
fi

MPS_LAB_SCREENSHOT="$(realpath "$shot")" \
    cargo test --release --test window_screenshot -- --ignored
echo "window test passed; screenshot at $shot"
