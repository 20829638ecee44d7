#!/bin/sh
# Create a venv when there is none: `make_venv.sh PYTHON VENV [TAG]` (TAG prefixes the messages).
# On a fresh Debian machine `python -m venv` needs pythonX.Y-venv: installed when root.
set -eu
PYTHON="$1"
VENV="$2"
TAG="${3:-setup}"
if [ -x "$VENV/bin/python" ]; then
    exit 0
fi
if ! "$PYTHON" -m venv "$VENV" 2>/dev/null; then
    rm -rf "$VENV"
    if [ "$(id -u)" = 0 ] && command -v apt-get >/dev/null 2>&1; then
        ver=$("$PYTHON" -c 'import sys; print(f"{sys.version_info[0]}.{sys.version_info[1]}")')
        echo "$TAG: $PYTHON cannot create a venv; installing python${ver}-venv"
        apt-get update -qq
        DEBIAN_FRONTEND=noninteractive apt-get install -y -qq "python${ver}-venv" || \
            DEBIAN_FRONTEND=noninteractive apt-get install -y -qq python3-venv
        "$PYTHON" -m venv "$VENV"
    else
        echo "$TAG: '$PYTHON -m venv' failed; install your distribution's venv package" \
             "(Debian: sudo apt-get install python3-venv) and run make again" >&2
        exit 1
    fi
fi
