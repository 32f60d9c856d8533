#!/usr/bin/env bash
# What tests/viewer.rs drives the viewer with: Debian's chromium (installed once, as root, from
# Debian's archive, when missing) and playwright-core (npm, pinned by package.json and
# package-lock.json, into target/viewer-node; it never downloads a browser of its own).
# tests/viewer.rs and .ci/run call it. Prints the folder that holds node_modules.
set -euo pipefail
here="$(cd "$(dirname "$0")" && pwd)"
if ! command -v chromium >/dev/null; then
  if [ "$(id -u)" != 0 ]; then
    echo "chromium is not installed and this is not root: run 'apt-get install chromium' as root" >&2
    exit 1
  fi
  export DEBIAN_FRONTEND=noninteractive
  apt-get update -qq >&2
  apt-get install -y -qq --no-install-recommends chromium fonts-dejavu-core >&2
fi
work="$here/../../target/viewer-node"
mkdir -p "$work"
if ! cmp -s "$here/package-lock.json" "$work/package-lock.json" 2>/dev/null \
   || [ ! -d "$work/node_modules/playwright-core" ]; then
  cp "$here/package.json" "$work/"
  if [ -e "$here/package-lock.json" ]; then
    cp "$here/package-lock.json" "$work/"
    (cd "$work" && npm ci --no-audit --no-fund --silent) >&2
  else
    (cd "$work" && npm install --no-audit --no-fund --silent) >&2
    cp "$work/package-lock.json" "$here/"
  fi
fi
(cd "$work" && pwd)
