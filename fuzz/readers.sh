#!/usr/bin/env bash
# Coverage-guided fuzzing of every point-file reader and the multipart decoder, one target
# after another, SECONDS each (default 600), on the seed corpora that `cargo test --release
# --test fuzz` writes: `fuzz/readers.sh [SECONDS [TARGET...]]` (all seven targets by default). Each target runs under its bounded allocator (fuzz_targets/bounded_alloc.rs):
# an allocation above 2x the input + 64 MiB aborts, and libFuzzer keeps the input as a crash.
# Also held: 2 GiB of RSS and 10 s per input. The summary (runs, coverage, crashes, the largest
# allocation above 2x its input, the panics a reader caught) goes to target/fuzz-readers/summary.txt.
# Needs cargo-fuzz (`cargo install cargo-fuzz`) and RUSTC_BOOTSTRAP for its nightly flags.
set -uo pipefail
cd "$(dirname "$0")"
seconds=${1:-600}
shift || true
targets=${*:-ply pcd xyz obj las e57 multipart}
out=target/fuzz-readers
mkdir -p "$out"
export RUSTC_BOOTSTRAP=1
cargo fuzz build -s none -a || exit 1
# The las target decompresses LAZ in this binary's laz-child, as the server does.
(cd .. && cargo build --release --bin pargcn) || exit 1
export PARGCN_LAZ_CHILD="$PWD/../target/release/pargcn"
for t in $targets; do
  mkdir -p "corpus/$t" "artifacts/$t"
  log="$out/$t.log"
  rm -f "$out/$t.alloc" "$out/$t.panics"
  PARGCN_FUZZ_ALLOC_LOG="$out/$t.alloc" PARGCN_FUZZ_PANIC_LOG="$out/$t.panics" cargo fuzz run -s none -a "$t" "corpus/$t" -- \
    -max_total_time="$seconds" -max_len=65536 -rss_limit_mb=2048 -timeout=10 \
    -print_final_stats=1 > "$log" 2>&1
  rc=$?
  runs=$(grep -o 'stat::number_of_executed_units: *[0-9]*' "$log" | grep -o '[0-9]*$')
  cov=$(grep -o 'cov: [0-9]*' "$log" | tail -1)
  crashes=$(ls "artifacts/$t" 2>/dev/null | wc -l)
  alloc=$(cat "$out/$t.alloc" 2>/dev/null || echo "largest allocation above 2x input: 0 bytes")
  panics=$(cat "$out/$t.panics" 2>/dev/null || echo "panics unwound: 0")
  echo "$t: exit $rc, ${runs:-?} runs, $cov, $crashes crash files; $alloc; $panics" | tee -a "$out/summary.txt"
done
