#!/usr/bin/env bash
# Set up armpose-gpu on a fresh Debian/Ubuntu machine, then run a job.
#
#   bash tools/dev.sh demo [ARGS...]   the main job (armpose-gpu demo ARGS)
#   bash tools/dev.sh test [ARGS...]   lint and format check, then the whole test suite (pytest ARGS)
#   bash tools/dev.sh lint             only the lint and format check (ruff, configured in pyproject.toml)
#   bash tools/dev.sh setup            only the set-up
#
# Installs what is missing, from nothing: Mesa's software Vulkan driver
# (lavapipe, Debian package mesa-vulkan-drivers) when no Vulkan driver is
# installed, python3-venv when venv is missing, a virtual environment in
# .venv (ARMPOSE_VENV overrides) and the package with its test extras; for
# the test job also Debian's chromium (the live page's end-to-end test).
set -euo pipefail
cd "$(dirname "$0")/.."
job=${1:-setup}
[ $# -gt 0 ] && shift
venv=${ARMPOSE_VENV:-.venv}

as_root() { if [ "$(id -u)" -eq 0 ]; then "$@"; else sudo "$@"; fi; }
apt_updated=0
apt_install() {
    if ! command -v apt-get >/dev/null 2>&1; then
        echo "armpose-gpu setup: please install $* with your package manager" >&2
        exit 1
    fi
    if [ $apt_updated -eq 0 ]; then as_root apt-get update -qq; apt_updated=1; fi
    as_root env DEBIAN_FRONTEND=noninteractive apt-get install -y -qq "$@" >/dev/null
}

have_vulkan_driver() {
    ldconfig -p 2>/dev/null | grep -q 'libvulkan.so.1' || return 1
    local f
    for f in /usr/share/vulkan/icd.d/*.json /etc/vulkan/icd.d/*.json ${VK_DRIVER_FILES:-} ${VK_ICD_FILENAMES:-}; do
        [ -e "$f" ] && return 0
    done
    return 1
}
if ! have_vulkan_driver; then
    echo "armpose-gpu setup: no Vulkan driver found; installing lavapipe (mesa-vulkan-drivers)" >&2
    apt_install mesa-vulkan-drivers libvulkan1
fi

if [ ! -x "$venv/bin/python" ]; then
    if ! python3 -m venv --help >/dev/null 2>&1 || ! python3 -c 'import ensurepip' >/dev/null 2>&1; then
        apt_install python3-venv
    fi
    python3 -m venv "$venv"
fi
"$venv/bin/python" -m pip install -q --disable-pip-version-check ".[test]"

if [ "$job" = test ] && ! command -v chromium >/dev/null 2>&1; then
    # the serve tests load the live page in headless Chromium (Debian's package)
    echo "armpose-gpu setup: installing chromium for the end-to-end page test" >&2
    apt_install chromium || echo "armpose-gpu setup: chromium not installed; its test will be skipped" >&2
fi

lint() {
    # the code CI accepts: ruff's lint rules and its formatting (pyproject.toml [tool.ruff])
    if ! "$venv/bin/ruff" check --quiet . || ! "$venv/bin/ruff" format --check --quiet .; then
        echo "armpose-gpu lint: fix with $venv/bin/ruff format . && $venv/bin/ruff check --fix ." >&2
        exit 1
    fi
}

case "$job" in
    setup) echo "armpose-gpu is installed in $venv (run $venv/bin/armpose-gpu --help)" ;;
    lint) lint ;;
    demo) exec "$venv/bin/armpose-gpu" demo "$@" ;;
    test) lint; exec "$venv/bin/python" -m pytest "$@" ;;
    *) echo "usage: bash tools/dev.sh {demo|test|lint|setup} [ARGS...]" >&2; exit 2 ;;
esac
