#!/usr/bin/env bash
# The hash of what the image build depends on beyond the sources: Cargo.toml, Cargo.lock,
# build.rs and deploy/ (its record of the last full run aside). `deploy/test.sh full` writes
# it to deploy/full-run.inputs when it passes; .ci/run runs the full path whenever the two
# differ, so a change to the build's inputs is never left to the light path alone.
set -euo pipefail
cd "$(dirname "$0")/.."
files=(Cargo.toml Cargo.lock build.rs $(git ls-files deploy | grep -v '^deploy/full-run.inputs$' | sort))
cat "${files[@]}" | sha256sum | cut -d' ' -f1
