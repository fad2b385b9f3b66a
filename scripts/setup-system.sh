#!/usr/bin/env bash
# System packages the project needs beyond PyPI. Quiet and idempotent.
#   (no argument)  libLLVM 19 for Mitsuba's llvm_ad_rgb variant (Dr.Jit loads it at run time)
#   --bench        also Mesa's llvmpipe through EGL, for the benchmark peers
set -euo pipefail

need=()
if ! compgen -G "/usr/lib/*/libLLVM-19.so*" >/dev/null && ! compgen -G "/usr/lib/llvm-19/lib/libLLVM*.so*" >/dev/null; then
    need+=(libllvm19)
fi
if [[ "${1:-}" == "--bench" ]]; then
    for pkg in libegl1 libegl-mesa0 libgl1-mesa-dri libgbm1; do
        dpkg -s "$pkg" >/dev/null 2>&1 || need+=("$pkg")
    done
fi
((${#need[@]})) || exit 0

if [[ $(id -u) -ne 0 ]] || ! command -v apt-get >/dev/null; then
    echo "setup: cannot install ${need[*]} (needs root and apt-get); Mitsuba will fall back to scalar_rgb" >&2
    exit 0
fi
echo "setup: installing ${need[*]}" >&2
export DEBIAN_FRONTEND=noninteractive
apt-get update -qq >/dev/null
apt-get install -y -qq --no-install-recommends "${need[@]}" >/dev/null
