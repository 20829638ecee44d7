#!/bin/sh
# Create Blender's Python module venv for the foreign-client check: `setup_bpy.sh [VENV]`.
# bpy 5.0.1 is built for Python 3.11 only, pins numpy 1.26 and takes about 1 GB,
# so it lives in a venv of its own (default .venv-bpy), never in the project's.
# Idempotent: does nothing when the venv already imports bpy 5.0.1.
set -eu
VENV="${1:-.venv-bpy}"
BPY_VERSION="5.0.1"
PYTHON="${BPY_PYTHON:-python3.11}"

if [ -x "$VENV/bin/python" ] && \
   "$VENV/bin/python" -m pip show bpy 2>/dev/null | grep -qx "Version: $BPY_VERSION"; then
    echo "setup-bpy: bpy $BPY_VERSION already installed in $VENV"
    exit 0
fi

# bpy wheels exist for CPython 3.11 only: find one, or install it on Debian when root.
if ! command -v "$PYTHON" >/dev/null 2>&1; then
    if [ "$(id -u)" = 0 ] && command -v apt-get >/dev/null 2>&1; then
        echo "setup-bpy: no $PYTHON on PATH; installing python3.11 and python3.11-venv"
        apt-get update -qq
        DEBIAN_FRONTEND=noninteractive apt-get install -y -qq python3.11 python3.11-venv
    else
        echo "setup-bpy: bpy $BPY_VERSION needs Python 3.11 and '$PYTHON' is not on PATH;" \
             "install it (Debian: sudo apt-get install python3.11 python3.11-venv)" \
             "or set BPY_PYTHON=/path/to/python3.11, and run make again" >&2
        exit 1
    fi
fi

sh "$(dirname "$0")/make_venv.sh" "$PYTHON" "$VENV" setup-bpy
"$VENV/bin/python" -m pip install --quiet --upgrade pip
"$VENV/bin/python" -m pip install --quiet "bpy==$BPY_VERSION"
echo "setup-bpy: bpy $BPY_VERSION installed in $VENV"
