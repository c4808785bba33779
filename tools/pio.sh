#!/usr/bin/env bash
# PlatformIO for this project, in its own tools venv (.venv-tools: pip install platformio scons),
# kept apart from the runtime's .venv.
#   tools/pio.sh run -d firmware -e uno                         build one environment
#   tools/pio.sh run -d firmware                                build the default (uno)
#   tools/pio.sh run -d firmware -e uno -t upload --upload-port /dev/ttyACM0
# Offline: when ../shared/tools/pio-offline-core sits beside the clone (CI has it; override with
# PIO_OFFLINE_CORE=path), PlatformIO's own atmelavr platform is pointed at Debian's avr-gcc,
# avr-libc, Arduino core and avrdude: nothing is downloaded. Without it this is plain `pio`, which
# downloads the atmelavr platform and its toolchain on first use (needs internet).
set -euo pipefail
root="$(cd "$(dirname "$0")/.." && pwd)"
venv="${PIO_VENV:-$root/.venv-tools}"
if [ ! -x "$venv/bin/pio" ] || ! "$venv/bin/python" -c 'import SCons' 2>/dev/null; then
    echo "pio.sh: installing PlatformIO into $venv (pip install platformio scons)" >&2
    python3 -m venv "$venv"
    "$venv/bin/pip" install -q "platformio==6.2.0" "scons==4.11.1" >&2
fi
offline="${PIO_OFFLINE_CORE:-$root/../shared/tools/pio-offline-core}"
if [ -x "$offline" ]; then
    eval "$(PIO="$venv/bin/pio" "$offline" "$root/.pio-core")"
elif [ -n "${REQUIRE_PIO_OFFLINE:-}" ]; then
    echo "pio.sh: $offline not found (REQUIRE_PIO_OFFLINE is set): put shared/ beside the clone" >&2
    exit 2
else
    echo "pio.sh: no pio-offline-core beside the clone: plain PlatformIO (downloads atmelavr on first use)" >&2
fi
export PLATFORMIO_SETTING_ENABLE_TELEMETRY=No PLATFORMIO_SETTING_CHECK_PLATFORMIO_INTERVAL=3650
exec "$venv/bin/pio" "$@"
