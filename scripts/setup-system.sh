#!/usr/bin/env bash
# System packages the project needs beyond PyPI, for `make setup` (and so `make test` and
# `make bench`). Quiet and idempotent: a package already installed is not asked for again, and
# apt-get runs only when something is missing (as root: CI on a fresh Debian machine).
#   libllvm19                     Mitsuba's llvm_ad_rgb variant (Dr.Jit loads libLLVM at run time)
#   libegl1 libegl-mesa0          Mesa's llvmpipe through headless EGL: the peer tests
#   libgl1-mesa-dri libgbm1       (tests/test_peers.py) and the benchmark peers
#   chromium                      headless browser of tests/crosscheck/test_report_browser.py
set -euo pipefail

need=()
if ! compgen -G "/usr/lib/*/libLLVM-19.so*" >/dev/null && ! compgen -G "/usr/lib/llvm-19/lib/libLLVM*.so*" >/dev/null; then
    need+=(libllvm19)
fi
for pkg in libegl1 libegl-mesa0 libgl1-mesa-dri libgbm1 chromium; do
    dpkg -s "$pkg" >/dev/null 2>&1 || need+=("$pkg")
done
((${#need[@]})) || exit 0

if [[ $(id -u) -ne 0 ]] || ! command -v apt-get >/dev/null; then
    echo "setup: cannot install ${need[*]} (needs root and apt-get): Mitsuba falls back to scalar_rgb" \
        "and the peer and browser tests skip (under CI=true they fail)" >&2
    exit 0
fi
echo "setup: installing ${need[*]}" >&2
export DEBIAN_FRONTEND=noninteractive
install() { apt-get install -y -qq --no-install-recommends "${need[@]}" >/dev/null; }
# a fresh machine has no package lists; stale lists show as a failed install: update, then retry
if ! compgen -G "/var/lib/apt/lists/*_Packages" >/dev/null || ! install 2>/dev/null; then
    apt-get update -qq >/dev/null
    install
fi
