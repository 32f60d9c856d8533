#!/usr/bin/env bash
# Installs Open CASCADE's Python bindings (cadquery-ocp-novtk, from PyPI) into target/occ-venv,
# once; tests/cad.rs and .ci/run call it. Prints the venv's python.
set -euo pipefail
cd "$(dirname "$0")/../.."
venv=target/occ-venv
if ! "$venv/bin/python" -c "import OCP" >/dev/null 2>&1; then
  python3 -m venv "$venv" >&2
  "$venv/bin/pip" install --quiet --disable-pip-version-check cadquery-ocp-novtk==8.0.1.1.0 >&2
fi
echo "$venv/bin/python"
