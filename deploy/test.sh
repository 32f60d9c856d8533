#!/usr/bin/env bash
# Builds the container image and runs the compose file for real, then checks the whole path:
# a parameterization through the published port, the health check, the `train` profile
# publishing a version into the model volume (only when it beats the model it replaces), its
# promotion, and the server's reload onto it. Validates the k8s manifests against their
# schemas too.
#
#   deploy/test.sh full    # builds deploy/Dockerfile itself (the cargo build in the builder)
#   deploy/test.sh light   # the Dockerfile's runtime stage around target/release/pargcn
#                          # (what .ci/run uses: CI has just built that binary)
#
# Needs root. Installs Debian's docker.io, docker-compose and mmdebstrap when missing and
# starts dockerd if none answers. Base images cannot be pulled on these machines, so the
# Dockerfile's FROM images are built locally as stand-ins: Debian rootfs from mmdebstrap,
# imported with `docker import` under the FROM names (the builder with gcc, libc6-dev, this
# machine's Rust toolchain and CA certificates; the runtime with a `nonroot` user, uid 65532).
set -euo pipefail
mode=${1:-light}
cd "$(dirname "$0")/.."
root=$PWD
work=$root/target/deploy-test
mkdir -p "$work"
image=registry.example.com/pargcn:test
port=${PARGCN_TEST_PORT:-18080}
compose=(docker-compose -p pargcn-test -f deploy/docker-compose.yml)
export PARGCN_IMAGE=$image PARGCN_PORT=$port
step() { printf '\n== %s\n' "$*"; }
fail() { echo "deploy/test.sh: FAILED: $*" >&2; exit 1; }

step "tools"
missing=()
command -v dockerd > /dev/null || missing+=(docker.io)
command -v docker-compose > /dev/null || missing+=(docker-compose)
command -v mmdebstrap > /dev/null || missing+=(mmdebstrap)
if ((${#missing[@]})); then
  DEBIAN_FRONTEND=noninteractive apt-get install -y -qq "${missing[@]}" > "$work/apt.log" 2>&1 \
    || { apt-get update -qq > /dev/null 2>&1 && DEBIAN_FRONTEND=noninteractive apt-get install -y -qq "${missing[@]}" > "$work/apt.log" 2>&1; }
fi
if ! docker info > /dev/null 2>&1; then
  nohup dockerd > "$work/dockerd.log" 2>&1 &
  for _ in $(seq 1 60); do docker info > /dev/null 2>&1 && break; sleep 1; done
  docker info > /dev/null 2>&1 || fail "dockerd did not start (see $work/dockerd.log)"
fi
docker version --format 'engine {{.Server.Version}}'

# A Debian rootfs imported under NAME; extra mmdebstrap arguments follow.
standin() {
  local name=$1; shift
  if docker image inspect "$name" > /dev/null 2>&1; then
    echo "stand-in $name: present"
    return
  fi
  echo "stand-in $name: building"
  mmdebstrap --quiet --variant=minbase "$@" bookworm "$work/rootfs.tar" http://deb.debian.org/debian
}

step "stand-in base images"
runtime_from=$(sed -n 's/^FROM \([^ ]*\)$/\1/p' deploy/Dockerfile | tail -1)
builder_from=$(sed -n 's/^FROM \([^ ]*\) AS build$/\1/p' deploy/Dockerfile)
if ! docker image inspect "$runtime_from" > /dev/null 2>&1; then
  standin "$runtime_from" --include=ca-certificates \
    --customize-hook='chroot "$1" useradd --uid 65532 --user-group --no-create-home --home-dir /home/nonroot nonroot'
  docker import "$work/rootfs.tar" "$runtime_from" > /dev/null
  rm -f "$work/rootfs.tar"
fi
# The builder stand-in has what the real rust:*-bookworm image has that the build needs: a C
# and C++ compiler and make (tikv-jemalloc-sys runs make). One built before it had them is
# built again.
if [ "$mode" = full ] && docker image inspect "$builder_from" > /dev/null 2>&1 \
    && ! docker run --rm --entrypoint sh "$builder_from" -c 'command -v make && command -v g++' > /dev/null 2>&1; then
  echo "stand-in $builder_from: lacks make or g++, rebuilding"
  docker rmi -f "$builder_from" > /dev/null
fi
if [ "$mode" = full ] && ! docker image inspect "$builder_from" > /dev/null 2>&1; then
  sysroot=$(rustc --print sysroot)
  standin "$builder_from" --include=gcc,g++,make,libc6-dev,ca-certificates \
    --customize-hook="mkdir -p \"\$1/usr/local/rust\" && cp -a '$sysroot'/. \"\$1/usr/local/rust/\"" \
    --customize-hook='cp /usr/local/share/ca-certificates/*.crt "$1/usr/local/share/ca-certificates/" 2>/dev/null || true' \
    --customize-hook='chroot "$1" update-ca-certificates > /dev/null'
  docker import \
    --change 'ENV PATH=/usr/local/rust/bin:/usr/local/cargo/bin:/usr/local/sbin:/usr/local/bin:/usr/sbin:/usr/bin:/sbin:/bin' \
    --change 'ENV CARGO_HOME=/usr/local/cargo' \
    "$work/rootfs.tar" "$builder_from" > /dev/null
  rm -f "$work/rootfs.tar"
fi

step "image ($mode)"
if [ "$mode" = full ]; then
  docker build -q -f deploy/Dockerfile -t "$image" . > /dev/null
else
  # The Dockerfile's runtime stage, verbatim but for where the binary and /models come from.
  [ -x target/release/pargcn ] || fail "light mode needs target/release/pargcn (cargo build --release)"
  ctx=$work/context
  rm -rf "$ctx" && mkdir -p "$ctx"
  cp target/release/pargcn "$ctx/pargcn"
  strip "$ctx/pargcn" 2> /dev/null || true
  cp -r deploy/models-dir "$ctx/models-dir"
  sed -n '/^FROM .*nonroot$/,$p' deploy/Dockerfile \
    | sed 's#^COPY --from=build /src/target/release/pargcn #COPY pargcn #; s#^COPY --from=build --chown=65532:65532 /src/deploy/models-dir #COPY --chown=65532:65532 models-dir #' \
    > "$ctx/Dockerfile"
  grep -q -- '--from=build' "$ctx/Dockerfile" && fail "the runtime stage copies something else from the builder"
  docker build -q -t "$image" "$ctx" > /dev/null
fi
docker image inspect "$image" --format 'image {{.Id}}: user {{.Config.User}}, {{.Size}} bytes'

cleanup() { "${compose[@]}" --profile train down -v --remove-orphans > /dev/null 2>&1 || true; }
trap cleanup EXIT
cleanup

step "compose: the server"
"${compose[@]}" up -d server
url=http://127.0.0.1:$port
for _ in $(seq 1 120); do
  health=$(docker inspect --format '{{.State.Health.Status}}' pargcn-test_server_1 2> /dev/null || echo none)
  [ "$health" = healthy ] && break
  sleep 1
done
echo "health check: $health"
[ "$health" = healthy ] || { "${compose[@]}" logs server | tail -20; fail "the container never became healthy"; }
curl -sf "$url/readyz" > /dev/null || fail "/readyz"
answer=$(curl -sf -H 'Content-Type: application/json' --data-binary @assets/examples/shiphull-264.json "$url/v1/parameterize") \
  || fail "POST /v1/parameterize through port $port"
python3 - "$answer" << 'EOF' || fail "the answer"
import json, sys
a = json.loads(sys.argv[1])
assert len(a["params"]) == 264, len(a["params"])
assert a["model"]["name"] == "pargcn-d2" and a["model"]["version"] == "1", a["model"]
print(f"parameterized 264 points through the port: model {a['model']['name']}@{a['model']['version']}, mse {a['mse']:.3e}")
EOF

default_model() { curl -sf "$url/v1/models" | python3 -c 'import json,sys; print(json.load(sys.stdin)["default"])'; }
versions() { curl -sf "$url/v1/models" | python3 -c 'import json,sys; print(" ".join(m["name"]+"@"+m["version"] for m in json.load(sys.stdin)["models"]))'; }
serves() { versions | grep -qw "$1"; }
default_is() { [ "$(default_model)" = "$1" ]; }
wait_for() { # DESCRIPTION COMMAND...: polls COMMAND (a function too) for up to 60 s
  local what=$1; shift
  for _ in $(seq 1 120); do "$@" && return 0; sleep 0.5; done
  fail "$what"
}

step "compose: the train profile (the non-root user writes the volume)"
run_train() { "${compose[@]}" --profile train run --rm -T train "$@"; }
# A baseline to beat for sure: an untrained network without the prior.
run_train model init --prior none --out /models/pargcn-d2/0 > /dev/null
tiny=(--prior=lpsp --train=8 --valid=4 --epochs=1 --batch=4 --quiet)
run_train train "${tiny[@]}" --out=/models/.runs/pargcn-d2/2 --publish=/models/pargcn-d2/2 --against=pargcn-d2@0 2>&1 \
  | tee "$work/train.log" | grep -E "published" || true
grep -q "^published pargcn-d2@2" "$work/train.log" || fail "the run did not publish over an untrained network"
wait_for "the server to load pargcn-d2@2" serves pargcn-d2@2
echo "served: $(versions)"
default_is pargcn-d2@1 || fail "a published version became the default without promotion"
echo "default still $(default_model): publishing does not promote"
# Against the trained default, the tiny run may lose: then nothing may appear.
run_train train "${tiny[@]}" --seed=2 --out=/models/.runs/pargcn-d2/3 --publish=/models/pargcn-d2/3 2>&1 \
  | tee "$work/train3.log" | grep -E "published" || true
if grep -q "^not published" "$work/train3.log"; then
  sleep 6 # a reload interval and a bit: had anything appeared, the server would list it
  serves pargcn-d2@3 && fail "a run that lost left pargcn-d2/3 behind"
  echo "a run that did not beat the default wrote no version"
else
  grep -q "^published pargcn-d2@3" "$work/train3.log" || fail "the second run neither published nor said why"
  echo "the second run beat the default and was published"
fi

step "promotion, then the reload"
run_train model promote pargcn-d2@2 --models /models
wait_for "the default to become pargcn-d2@2" default_is pargcn-d2@2
version=$(curl -sf -H 'Content-Type: application/json' --data-binary @assets/examples/shiphull-264.json "$url/v1/parameterize" \
  | python3 -c 'import json,sys; print(json.load(sys.stdin)["model"]["version"])')
[ "$version" = 2 ] || fail "a request naming no model got version $version after the promotion"
echo "default $(default_model); a request naming no model is served by version $version"

step "k8s manifests against their schemas (kubernetes-validate, PyPI)"
[ -x "$work/venv/bin/kubernetes-validate" ] || {
  python3 -m venv "$work/venv"
  "$work/venv/bin/pip" install --quiet --disable-pip-version-check kubernetes-validate==1.37.0
}
"$work/venv/bin/kubernetes-validate" --strict --quiet deploy/k8s/*.yaml
echo "k8s: $(ls deploy/k8s/*.yaml | wc -l) manifests valid"

if [ "$mode" = full ]; then
  # The inputs this full run passed on, for .ci/run to compare with (commit the file).
  echo "$(deploy/inputs.sh) $(date -u +%Y-%m-%dT%H:%MZ) full run passed" > deploy/full-run.inputs
fi

echo
echo "deploy/test.sh $mode: ok"
