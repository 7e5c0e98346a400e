#!/usr/bin/env bash
# tests/fuzz/run.sh [SECONDS] - builds both fuzz targets with clang
# (-fsanitize=fuzzer,address,undefined) and runs libFuzzer for SECONDS in
# total (default 60), a third each:
#   gate   fuzz_reader: the bytes as they are, checksums enforced (the
#          header and directory checks in front of them, and their refusal);
#   trace  fuzz_trace: checksums re-sealed, so mutations reach the
#          structural validation, the frame decoder, refit, the BVH8
#          collapse and every traversal mode (single rays, any hit, 2x2,
#          8x8 and 16x16 packets on BVH2, skd and BVH8) - run twice, with
#          the CPU's packet kernels and with RTPACK_SIMD=avx2 (on an AVX-512
#          CPU large BVH2 packets otherwise never reach the AVX2 kernel).
# Each run works on a scratch copy of tests/fuzz/corpus/ in $BUILD/corpus-*.
# Crashes are left in $BUILD/{gate,trace,trace-avx2}-crash-* (and leak-,
# timeout-, oom-); to turn one into a regression once it is fixed, add it to
# tests/fuzz/corpus/ (ctest fuzz_replay / fuzz_trace_replay replay it).
# Exit status: 0, or the first failing run's libFuzzer status (all runs
# are made either way). RTPACK_FUZZ_CFLAGS adds compiler flags (e.g.
# -fno-sanitize=float-cast-overflow to look past a known finding locally).
set -euo pipefail
secs=${1:-60}
root="$(cd "$(dirname "$0")/../.." && pwd)"
build="${RTPACK_FUZZ_BUILD:-$root/build-fuzz}"
cc="${CC_FUZZ:-$(command -v clang || command -v clang-14)}"
mkdir -p "$build/obj"
xx_cflags=$(pkg-config --cflags libxxhash 2>/dev/null || true)
xx_libs=$(pkg-config --libs libxxhash 2>/dev/null || echo -lxxhash)
arch=(-mavx2 -mfma -mf16c -mbmi2 -mlzcnt -mpopcnt)
cflags=(-std=c11 -O1 -g -fno-omit-frame-pointer -fsanitize=address,undefined -fno-sanitize-recover=undefined
  -fopenmp "${arch[@]}" -D_POSIX_C_SOURCE=200809L -D_DEFAULT_SOURCE -DRTPACK_VERSION_STRING='"fuzz"'
  -DRTPACK_AVX512=1 -I"$root/format" -I"$root/accel" -I"$root/render" $xx_cflags ${RTPACK_FUZZ_CFLAGS:-})
# The project's code as a static library (only what a target uses is
# linked), instrumented for coverage without libFuzzer's main.
objs=()
for src in "$root"/format/*.c "$root"/accel/*.c "$root/render/live.c"; do
  obj="$build/obj/$(basename "$(dirname "$src")")_$(basename "$src" .c).o"
  extra=()
  [[ $src == */traverse_packet_avx512.c ]] && extra=(-mavx512f -mavx512vl -mavx512bw -mavx512dq)
  "$cc" "${cflags[@]}" "${extra[@]}" -fsanitize=fuzzer-no-link -c "$src" -o "$obj"
  objs+=("$obj")
done
rm -f "$build/librtpack_fuzz.a"
ar rcs "$build/librtpack_fuzz.a" "${objs[@]}"
libs=(-lmeshoptimizer -lzstd $xx_libs -lm -pthread)
for t in fuzz_reader fuzz_trace; do
  "$cc" "${cflags[@]}" -fsanitize=fuzzer "$root/tests/fuzz/$t.c" "$root/tests/fuzz/fuzz_pack.c" \
    "$build/librtpack_fuzz.a" -o "$build/$t" "${libs[@]}"
done
cd "$build"
export ASAN_OPTIONS=detect_leaks=1:abort_on_error=1 UBSAN_OPTIONS=print_stacktrace=1:halt_on_error=1
export OMP_NUM_THREADS=1
status=0
# run NAME TARGET SECONDS [ENV=VALUE...]: one libFuzzer run; the log is
# kept in NAME.log and only its end is shown.
run() {
  local name=$1 target=$2 t=$3
  shift 3
  mkdir -p "corpus-$name"
  cp -n "$root"/tests/fuzz/corpus/* "corpus-$name/" 2>/dev/null || true
  echo "fuzz: $name ($target, ${t}s${*:+, $*})"
  if env "$@" "./$target" -max_total_time="$t" -max_len=65536 -timeout=10 -rss_limit_mb=2048 \
      -print_final_stats=1 -artifact_prefix="$name-" "corpus-$name" > "$name.log" 2>&1; then
    tail -n 12 "$name.log"
  else
    local rc=$?
    tail -n 60 "$name.log"
    echo "fuzz: $name failed ($rc); inputs: $build/$name-*"
    [[ $status != 0 ]] || status=$rc
  fi
}
third=$(( secs / 3 > 0 ? secs / 3 : 1 ))
run gate fuzz_reader "$third"
run trace fuzz_trace "$third"
run trace-avx2 fuzz_trace "$(( secs - 2 * third > 0 ? secs - 2 * third : 1 ))" RTPACK_SIMD=avx2
exit "$status"
