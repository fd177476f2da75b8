#!/usr/bin/env bash
# Create .venv/ and install everything deburr_lab needs; safe to run again.
# Called by `make figures` and `make test`; nothing here needs doing by hand.
set -euo pipefail
cd "$(dirname "$0")/.."

PYTHON=${PYTHON:-python3.11}
command -v "$PYTHON" >/dev/null 2>&1 || PYTHON=python3

# open3d's wheel links against libusb-1.0 (and libgomp); VTK renders off screen on its own.
need_pkgs=()
ldconfig -p 2>/dev/null | grep -q 'libusb-1.0.so.0' || need_pkgs+=(libusb-1.0-0)
ldconfig -p 2>/dev/null | grep -q 'libgomp.so.1' || need_pkgs+=(libgomp1)
if [ ${#need_pkgs[@]} -gt 0 ]; then
    if [ "$(id -u)" = 0 ] && command -v apt-get >/dev/null 2>&1; then
        echo "bootstrap: installing system libraries: ${need_pkgs[*]}"
        apt-get update -qq >/dev/null
        DEBIAN_FRONTEND=noninteractive apt-get install -y -qq "${need_pkgs[@]}" >/dev/null
    else
        echo "bootstrap: missing system libraries: ${need_pkgs[*]}" >&2
        echo "bootstrap: install them with: sudo apt-get install ${need_pkgs[*]}" >&2
        exit 1
    fi
fi

if [ ! -x .venv/bin/python ]; then
    echo "bootstrap: creating .venv with $("$PYTHON" --version)"
    "$PYTHON" -m venv .venv
fi
.venv/bin/python -m pip install --quiet --disable-pip-version-check -r environment.txt
.venv/bin/python -m pip install --quiet --disable-pip-version-check --no-deps --no-build-isolation -e .
# dash (a dependency of open3d) ships a JupyterLab 2 source extension that makes JupyterLab ask
# for a rebuild ("Build Recommended") on every start; nothing here uses dash inside JupyterLab.
rm -f .venv/share/jupyter/lab/extensions/dash-jupyterlab.tgz
# Compile the numba kernels now (~20 s once) so that no later run pays for the JIT: numba caches
# them next to the sources, where the CLI, notebooks and tests all load them in < 1 s.
.venv/bin/python -m deburr_lab.warmup
echo "bootstrap: .venv ready"
