#!/usr/bin/env bash
# tests/fuzz/run.sh SECONDS - builds the reader fuzz target with clang
# (-fsanitize=fuzzer,address,undefined) and runs libFuzzer for SECONDS on a
# scratch copy of the seed corpus tests/fuzz/corpus/. New crashes are left in
# $BUILD/crash-* (add them to the corpus once fixed). Exit status: libFuzzer's.
set -euo pipefail
secs=${1:-60}
root="$(cd "$(dirname "$0")/../.." && pwd)"
build="${RTPACK_FUZZ_BUILD:-$root/build-fuzz}"
cc="${CC_FUZZ:-$(command -v clang || command -v clang-14)}"
mkdir -p "$build/corpus"
cp -n "$root"/tests/fuzz/corpus/* "$build/corpus/" 2>/dev/null || true
xx_cflags=$(pkg-config --cflags libxxhash 2>/dev/null || true)
xx_libs=$(pkg-config --libs libxxhash 2>/dev/null || echo -lxxhash)
"$cc" -std=c11 -O1 -g -fno-omit-frame-pointer -fsanitize=fuzzer,address,undefined \
  -fno-sanitize-recover=undefined -D_POSIX_C_SOURCE=200809L -D_DEFAULT_SOURCE \
  -DFUZZING_BUILD_MODE_UNSAFE_FOR_PRODUCTION -DRTPACK_VERSION_STRING='"fuzz"' -I"$root/format" $xx_cflags \
  "$root/tests/fuzz/fuzz_reader.c" "$root/format/rtpack_read.c" "$root/format/frame_codec.c" \
  "$root/format/normals.c" "$root/format/rtp_base.c" "$root/format/rtp_nodes_validate.c" -o "$build/fuzz_reader" -lmeshoptimizer -lzstd $xx_libs -lm -pthread
cd "$build"
export ASAN_OPTIONS=detect_leaks=1:abort_on_error=1 UBSAN_OPTIONS=print_stacktrace=1:halt_on_error=1
# libFuzzer logs every new input; keep the log and show only its end.
if ./fuzz_reader -max_total_time="$secs" -max_len=65536 -timeout=10 -rss_limit_mb=2048 -print_final_stats=1 corpus \
    > fuzz.log 2>&1; then
  tail -n 12 fuzz.log
else
  rc=$?
  tail -n 60 fuzz.log
  exit $rc
fi
