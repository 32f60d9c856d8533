#!/usr/bin/env bash
# Makes FreeCAD 0.20's Python modules available (Debian's freecad-python3), installing the
# package once when they are missing (as root, from Debian's archive); tests/cad.rs and .ci/run
# call it. Prints the directory that holds FreeCAD.so.
set -euo pipefail
lib=/usr/lib/freecad-python3/lib
if [ ! -e "$lib/FreeCAD.so" ]; then
  if [ "$(id -u)" != 0 ]; then
    echo "FreeCAD is not installed and this is not root: run 'apt-get install freecad-python3' as root" >&2
    exit 1
  fi
  export DEBIAN_FRONTEND=noninteractive
  apt-get update -qq >&2
  apt-get install -y -qq --no-install-recommends freecad-python3 >&2
fi
echo "$lib"
