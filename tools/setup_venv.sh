#!/bin/sh
# Create the venv and install fiton-usd with its extras: `setup_venv.sh PYTHON VENV`.
# On a fresh Debian machine `python3 -m venv` needs python3-venv: install it when root.
set -eu
PYTHON="$1"
VENV="$2"
if [ ! -x "$VENV/bin/python" ]; then
    if ! "$PYTHON" -m venv "$VENV" 2>/dev/null; then
        rm -rf "$VENV"
        if [ "$(id -u)" = 0 ] && command -v apt-get >/dev/null 2>&1; then
            ver=$("$PYTHON" -c 'import sys; print(f"{sys.version_info[0]}.{sys.version_info[1]}")')
            echo "setup: $PYTHON cannot create a venv; installing python${ver}-venv"
            apt-get update -qq
            DEBIAN_FRONTEND=noninteractive apt-get install -y -qq "python${ver}-venv" || \
                DEBIAN_FRONTEND=noninteractive apt-get install -y -qq python3-venv
            "$PYTHON" -m venv "$VENV"
        else
            echo "setup: '$PYTHON -m venv' failed; install your distribution's venv package" \
                 "(Debian: sudo apt-get install python3-venv) and run make again" >&2
            exit 1
        fi
    fi
fi
"$VENV/bin/python" -m pip install --quiet --upgrade pip
"$VENV/bin/python" -m pip install --quiet -e ".[capture,render,validate,dev]"
echo "setup: fiton-usd installed in $VENV"
