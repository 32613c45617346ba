#!/usr/bin/env bash
# System tools some tests need beyond pip: the firmware cross toolchains (arm-none-eabi, QEMU,
# avr-gcc, simavr: firmware_module/scripts/install-cross.sh) and Debian's chromium (the HTML
# report rendered in a real browser). Installs what is missing with apt-get when it can (root,
# or sudo without a password); otherwise says why, and those tests skip. Never fails, so the
# README's test command goes on to pytest. MAVID_NO_SYSTEM_TOOLS=1 skips it.
set -uo pipefail
cd "$(dirname "$0")/.."
say() { echo "install-test-tools: $*"; }
if [ "${MAVID_NO_SYSTEM_TOOLS:-}" = 1 ]; then
  say "MAVID_NO_SYSTEM_TOOLS=1: not installing system tools (cross and browser tests skip)"
  exit 0
fi
if ! command -v apt-get >/dev/null 2>&1; then
  say "no apt-get on this system: install an arm-none-eabi toolchain, qemu-system-arm, avr-gcc," \
      "simavr and chromium yourself, or their tests skip"
  exit 0
fi
SUDO=""
if [ "$(id -u)" -ne 0 ]; then
  if sudo -n true 2>/dev/null; then SUDO="sudo -n"; else
    say "not root and no password-less sudo: run 'sudo $0' once, or the firmware cross" \
        "tests and the browser test skip"
    exit 0
  fi
fi
firmware_module/scripts/install-cross.sh \
  || say "cross toolchains not installed (see above): the cross tests skip"
if command -v chromium >/dev/null 2>&1; then
  say "chromium present ($(command -v chromium))"
else
  export DEBIAN_FRONTEND=noninteractive
  { $SUDO apt-get update -qq && $SUDO apt-get install -y -qq --no-install-recommends chromium; } \
    && say "installed chromium" \
    || say "chromium not installed (see above): the browser test skips"
fi
exit 0
