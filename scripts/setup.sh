#!/usr/bin/env bash
# Set up graspbench on a fresh machine: system EGL for offscreen rendering, chromium for the
# report's browser test, bubblewrap for the policy sandbox, a venv, the package.
set -euo pipefail
cd "$(dirname "$0")/.."
PYTHON=${PYTHON:-python3}
VENV=${VENV:-.venv}

# apt_install WHAT PACKAGE...: install Debian packages (with sudo when not root).
apt_install() {
  local what=$1; shift
  echo "setup: installing $what ($*)" >&2
  local sudo=""; [ "$(id -u)" -ne 0 ] && sudo="sudo"
  $sudo apt-get update -qq || true
  DEBIAN_FRONTEND=noninteractive $sudo apt-get install -y -qq "$@" >/dev/null
}

# MuJoCo renders offscreen through EGL (MUJOCO_GL=egl); Debian's Mesa provides it.
if ! ldconfig -p 2>/dev/null | grep -q 'libEGL.so.1' || ! ls /usr/share/glvnd/egl_vendor.d/*mesa* >/dev/null 2>&1; then
  apt_install EGL libegl1 libegl-mesa0 libgl1 libgles2
fi

# The report's browser test (tests/test_html_report.py) opens the page in headless chromium
# (about 77 MB); the test is skipped where it is missing.
if ! command -v chromium >/dev/null 2>&1; then
  apt_install "the headless browser for the report test" chromium \
    || echo "setup: could not install chromium; the report's browser test will be skipped" >&2
fi

# Policies other than graspbench's own run in the bubblewrap sandbox (graspbench run
# --isolation, docs/running.md); without it they run in plain processes, with a warning.
if ! command -v bwrap >/dev/null 2>&1; then
  apt_install "the policy sandbox" bubblewrap \
    || echo "setup: could not install bubblewrap; policies will run unsandboxed, in plain processes" >&2
fi

if [ ! -x "$VENV/bin/python" ]; then
  "$PYTHON" -m venv "$VENV"
fi
"$VENV/bin/python" -m pip install -q --upgrade pip >/dev/null 2>&1 || true
# ray (graspbench run --backend ray) adds about 80 MB of download, 250 MB installed
# scripts/constraints.txt: the MuJoCo, mink, trimesh, CoACD, numpy (and OpenCV) the committed results were made with
"$VENV/bin/python" -m pip install -q -c scripts/constraints.txt -e ".[${GRASPBENCH_EXTRAS:-dev,learned,ray,ycb}]"
# the example policy plugin, installed the way an outside package would be
"$VENV/bin/python" -m pip install -q -e policies/example_plugin
touch "$VENV/.graspbench-installed"
echo "setup: done ($("$VENV/bin/python" -c 'import graspbench, mujoco; print("graspbench", graspbench.__version__, "mujoco", mujoco.__version__)'))" >&2
