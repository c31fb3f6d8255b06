#!/bin/sh
# run_callgrind.sh WHAT N [--kernels]: instructions per tick (or per phase) over N ticks of
# each configuration. Builds libcgctl.so (needs valgrind's headers) on first use.
here=$(cd "$(dirname "$0")" && pwd)
root=$(cd "$here/../.." && pwd)
[ -f "$here/libcgctl.so" ] || gcc -O2 -shared -fPIC -o "$here/libcgctl.so" "$here/cgctl.c" || exit 1
out=$(mktemp -d)
valgrind --tool=callgrind --instr-atstart=no --collect-atstart=no \
    --callgrind-out-file="$out/cg.out" "$root/.venv/bin/python" "$here/callgrind_phases.py" "$@" \
    >"$out/log" 2>&1 || { cat "$out/log"; exit 1; }
ir=$(awk '/^summary:/ {print $2}' "$out/cg.out")
echo "$1${3:+ $3}: $((ir / ($2 * 6))) instructions per tick ($out/cg.out)"
