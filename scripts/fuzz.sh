#!/usr/bin/env bash
# Builds every fuzz/fuzz_*.cpp target with clang + libFuzzer + ASan/UBSan in build-fuzz/ and runs
# each for SECONDS (default 30). Seeds come from fuzz/corpus/<target>/ when present; the working
# corpus and any crash reproducers stay under build-fuzz/ (committed seeds are never modified).
#   scripts/fuzz.sh [SECONDS] [TARGET...]
# Exit status: non-zero when a target failed to build or found a crash.
set -uo pipefail

seconds="${1:-30}"
shift || true
root="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
build="$root/build-fuzz"
jobs="${JOBS:-2}"

if [[ $# -gt 0 ]]; then
    targets=("$@")
else
    targets=()
    for src in "$root"/fuzz/fuzz_*.cpp; do
        [[ -e "$src" ]] && targets+=("$(basename "$src" .cpp)")
    done
fi
if [[ ${#targets[@]} -eq 0 ]]; then
    echo "fuzz.sh: no fuzz/fuzz_*.cpp targets" >&2
    exit 1
fi

CC=clang CXX=clang++ cmake -S "$root" -B "$build" -DCMAKE_BUILD_TYPE=RelWithDebInfo \
    -DMAPDIFF_BUILD_FUZZ=ON -DMAPDIFF_BUILD_TESTS=OFF -DMAPDIFF_BUILD_BENCH=OFF \
    -DMAPDIFF_BUILD_ROS=OFF >/dev/null ||
    { echo "fuzz.sh: cmake configure failed" >&2; exit 1; }

status=0
declare -A result
for t in "${targets[@]}"; do
    if ! cmake --build "$build" --target "$t" -j "$jobs" >"$build/$t.build.log" 2>&1; then
        echo "fuzz.sh: $t failed to build (see $build/$t.build.log)" >&2
        result[$t]="build failed"
        status=1
        continue
    fi
    corpus="$build/corpus/$t"
    artifacts="$build/artifacts/$t"
    mkdir -p "$corpus" "$artifacts"
    [[ -d "$root/fuzz/corpus/$t" ]] && cp -n "$root/fuzz/corpus/$t"/* "$corpus"/ 2>/dev/null
    echo "fuzz.sh: running $t for ${seconds}s"
    if "$build/bin/$t" "$corpus" -max_total_time="$seconds" -max_len=65536 -rss_limit_mb=2048 \
        -timeout=10 -print_final_stats=1 -artifact_prefix="$artifacts/" \
        >"$build/$t.fuzz.log" 2>&1; then
        result[$t]="ok ($(grep -m1 -o 'stat::number_of_executed_units: *[0-9]*' \
            "$build/$t.fuzz.log" | grep -o '[0-9]*$') runs)"
    else
        result[$t]="CRASH: $(ls -t "$artifacts" | head -1) (log $build/$t.fuzz.log)"
        status=1
    fi
done

for t in "${targets[@]}"; do echo "$t: ${result[$t]}"; done
exit "$status"
