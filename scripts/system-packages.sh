#!/bin/sh
# System packages forgepath's test suite needs beyond its Python wheels: Chromium, for the test
# that opens the HTML report in a real headless browser (tests/test_report_html.py).
# The main job needs nothing here: MuJoCo renders offscreen through the system's EGL (libegl1,
# libgl1-mesa-dri on Debian), a C++ compiler builds the generated code, and ffmpeg comes in
# the imageio-ffmpeg wheel.
#
# Idempotent: does nothing when chromium is already on PATH. Installs with apt-get (Debian,
# Ubuntu) as root or through sudo; elsewhere it says what to install and fails.
set -eu

if command -v chromium >/dev/null 2>&1 || command -v chromium-browser >/dev/null 2>&1; then
    exit 0
fi
if ! command -v apt-get >/dev/null 2>&1; then
    echo "forgepath: install Chromium with your system's package manager (the report's browser test needs it)" >&2
    exit 1
fi
SUDO=""
if [ "$(id -u)" -ne 0 ]; then
    SUDO="sudo"
fi
echo "forgepath: installing chromium (apt-get) for the HTML report's browser test ..." >&2
$SUDO apt-get update -qq
DEBIAN_FRONTEND=noninteractive $SUDO apt-get install -y -qq chromium >/dev/null
