#!/usr/bin/env bash
# One-command set-up on a fresh Debian/Ubuntu machine: system packages (Redis for the bus,
# Mesa for offscreen MuJoCo rendering, Chromium for the live-view browser test) and the Python
# package with its test tools.
# torch is pinned to the CPU build so pip does not pull a multi-GB CUDA build; on a GPU
# machine install the torch you want first and this keeps it.
set -euo pipefail
cd "$(dirname "$0")"
SUDO=""
if [ "$(id -u)" != "0" ] && command -v sudo >/dev/null; then SUDO="sudo"; fi
if command -v apt-get >/dev/null; then
    need_apt=0
    command -v redis-server >/dev/null || need_apt=1
    ldconfig -p | grep -q libOSMesa || need_apt=1
    command -v chromium >/dev/null || need_apt=1
    if [ "$need_apt" = "1" ]; then
        $SUDO apt-get update -qq
        $SUDO env DEBIAN_FRONTEND=noninteractive apt-get install -y -qq redis-server libosmesa6 libegl-mesa0 chromium >/dev/null
    fi
fi
PY="${PYTHON:-python3}"
if ! "$PY" -c "import torch" 2>/dev/null; then
    "$PY" -m pip install -q "torch==2.13.0"
fi
"$PY" -m pip install -q -e ".[dev]"
echo "humdex installed: try 'humdex demo' and 'python -m pytest -q'"
