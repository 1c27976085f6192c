#!/usr/bin/env bash
# Set up sandflow on a fresh Debian 12 machine: a virtual environment in .venv with the
# package installed. With --tests, also the test dependencies and the external codes the
# tests run (OpenFOAM from Debian's packages; needs root or sudo).
set -euo pipefail
cd "$(dirname "$0")/.."
want_tests=0
[ "${1:-}" = "--tests" ] && want_tests=1

if [ ! -x .venv/bin/python ]; then
    python3 -m venv .venv
fi
.venv/bin/python -m pip install -q --upgrade pip >/dev/null 2>&1 || true
if [ "$want_tests" = 1 ]; then
    .venv/bin/python -m pip install -q -e '.[test]'
else
    .venv/bin/python -m pip install -q -e .
fi

# compile the native DEM's numba kernels now, so the first run does not wait for them
echo "setup: compiling the native DEM (numba, once: about a minute)" >&2
.venv/bin/python -m harness.compile

if [ "$want_tests" = 1 ] && ! command -v simpleFoam >/dev/null 2>&1; then
    SUDO=""
    [ "$(id -u)" = 0 ] || SUDO="sudo"
    echo "setup: installing OpenFOAM (Debian package openfoam, about 2 minutes)" >&2
    $SUDO apt-get update -qq
    DEBIAN_FRONTEND=noninteractive $SUDO apt-get install -y -qq openfoam >/dev/null
fi
echo "setup: done (.venv ready)" >&2
