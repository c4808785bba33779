#!/usr/bin/env bash
# Installs the Debian packages the project needs (idempotent; needs root or sudo).
#   python3-venv            the virtual environment on a stock Debian python
#   gcc-avr avr-libc ...    the firmware toolchain and the Arduino core (CI builds without PlatformIO)
#   simavr libsimavr-dev    runs the real firmware in CI
#   avrdude                 flashes the firmware (make -C firmware flash; the simulated upload in CI)
#   clang libclang-rt-14-dev  libFuzzer + ASan/UBSan for the frame-decoder fuzzer
#   libelf-dev              needed by simavr's headers to load .elf files
#   chromium fonts-dejavu-core  the live view's browser test (headless, offline)
set -euo pipefail
pkgs=(gcc-avr avr-libc binutils-avr arduino-core-avr simavr libsimavr-dev libelf-dev avrdude
      clang libclang-rt-14-dev make gcc pkg-config chromium fonts-dejavu-core)
if ! python3 -c 'import venv, ensurepip' >/dev/null 2>&1; then pkgs+=(python3-venv); fi
missing=()
for p in "${pkgs[@]}"; do
    dpkg-query -W -f='${Status}' "$p" 2>/dev/null | grep -q "install ok installed" || missing+=("$p")
done
if [ ${#missing[@]} -eq 0 ]; then exit 0; fi
SUDO=""
if [ "$(id -u)" -ne 0 ]; then
    if command -v sudo >/dev/null; then SUDO=sudo; else
        echo "install-system-deps: need root to install: ${missing[*]}" >&2; exit 1; fi
fi
echo "install-system-deps: installing ${missing[*]}"
export DEBIAN_FRONTEND=noninteractive
$SUDO apt-get update -qq
$SUDO apt-get install -y -qq --no-install-recommends "${missing[@]}" >/dev/null
