#!/bin/sh
# Mitsuba's CPU variants need LLVM >= 16 (the system's 14/15 crash in code generation).
# Install Debian's libllvm19 when no suitable libLLVM is found and we are root.
set -eu
found=""
for dir in /usr/lib/x86_64-linux-gnu /usr/lib/aarch64-linux-gnu /usr/lib64 /usr/lib /usr/local/lib; do
    for v in 22 21 20 19 18 17 16; do
        for f in "$dir/libLLVM-$v.so" "$dir/libLLVM.so.$v" "$dir/libLLVM.so.$v.1" "$dir/llvm-$v/lib/libLLVM.so"; do
            if [ -e "$f" ]; then found="$f"; break 3; fi
        done
    done
done
if [ -n "$found" ]; then
    exit 0
fi
if [ "$(id -u)" = 0 ] && command -v apt-get >/dev/null 2>&1; then
    echo "setup: no libLLVM >= 16 found; installing Debian's libllvm19 for Mitsuba"
    apt-get update -qq
    DEBIAN_FRONTEND=noninteractive apt-get install -y -qq libllvm19
else
    echo "setup: Mitsuba's LLVM variants need libLLVM >= 16, none found." >&2
    echo "       Debian/Ubuntu: sudo apt-get install libllvm19   (rendering falls back to" >&2
    echo "       the ~40x slower scalar_rgb variant until then)" >&2
fi
