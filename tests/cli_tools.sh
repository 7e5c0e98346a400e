#!/usr/bin/env bash
# CLI contract tests for rtpack and rtplay: exit codes, one-line errors that
# name the file and place, atomic outputs, frame numbering.
# Usage: cli_tools.sh RTPACK RTPLAY [SHARED_DATA]
set -u
RTPACK=$1 RTPLAY=$2
T=$(mktemp -d "${TMPDIR:-/tmp}/rtpack-cli.XXXXXX")
trap 'rm -rf "$T"' EXIT
pass=0 fail=0

# expect CODE "description" cmd...   (stderr kept in $T/err, stdout in $T/out)
expect() {
  local want=$1 what=$2; shift 2
  "$@" >"$T/out" 2>"$T/err"
  local got=$?
  if [ "$got" = "$want" ]; then pass=$((pass+1)); else
    fail=$((fail+1)); echo "FAIL: $what: exit $got, want $want"; sed 's/^/  | /' "$T/err" | head -5
  fi
}
# grep_err PATTERN "description": the last command's stderr matches
grep_err() {
  if grep -qE -- "$1" "$T/err"; then pass=$((pass+1)); else
    fail=$((fail+1)); echo "FAIL: $2: stderr lacks /$1/"; sed 's/^/  | /' "$T/err" | head -5
  fi
}
check() { if eval "$1"; then pass=$((pass+1)); else fail=$((fail+1)); echo "FAIL: $2"; fi; }

expect 0 "rtpack --help" "$RTPACK" --help
check 'grep -q "Usage:" "$T/out"' "help on stdout"
expect 0 "rtpack --version" "$RTPACK" --version
expect 0 "rtplay --help" "$RTPLAY" --help
expect 1 "rtpack without command" "$RTPACK"
expect 1 "unknown command" "$RTPACK" frobnicate
grep_err "unknown command" "unknown command message"
check '[ $(wc -l < "$T/err") -le 2 ]' "usage error is one line plus a hint"
expect 1 "compile without -o" "$RTPACK" compile x.obj
expect 1 "bad tolerance" "$RTPACK" compile x.obj -o "$T/x.rtpack" --tolerance abc
expect 2 "missing input" "$RTPACK" compile "$T/none.obj" -o "$T/x.rtpack"
grep_err "none.obj" "missing input named"
check '[ ! -e "$T/x.rtpack" ]' "no output after a failed compile"

# Malformed OBJ: error names file and line; exit 3; no output left behind.
printf 'v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 7\n' > "$T/bad.obj"
expect 3 "index out of range" "$RTPACK" compile "$T/bad.obj" -o "$T/bad.rtpack"
grep_err "bad.obj:4" "error names file:line"
check '[ ! -e "$T/bad.rtpack" ] && [ -z "$(ls "$T" | grep tmp)" ]' "no partial or temporary output"
printf 'v 0 0 nan\nv 1 0 0\nv 0 1 0\nf 1 2 3\n' > "$T/nan.obj"
expect 3 "non-finite coordinate refused" "$RTPACK" compile "$T/nan.obj" -o "$T/nan.rtpack"

# The sample end to end.
expect 0 "sample rigid" "$RTPACK" sample rigid -o "$T/rigid" --frames 12
input=$(cat "$T/out")
expect 0 "compile rigid" "$RTPACK" compile "$input" -o "$T/rigid.rtpack" --json
check 'python3 -c "import json,sys; d=json.load(open(\"$T/out\")); assert d[\"classes\"][\"rigid\"]==3 and d[\"classes\"][\"static\"]==1 and d[\"triangles\"]>0 and d[\"file_bytes\"]>0 and \"build_ms\" in d and \"sah_cost\" in d"' "compile --json fields and classes"
expect 0 "compile rigid on 1 thread" "$RTPACK" compile "$input" -o "$T/rigid-t1.rtpack" --threads 1 --json
expect 0 "compile rigid on 2 threads" "$RTPACK" compile "$input" -o "$T/rigid-t2.rtpack" --threads 2 -q
check 'cmp -s "$T/rigid-t1.rtpack" "$T/rigid-t2.rtpack" && cmp -s "$T/rigid.rtpack" "$T/rigid-t2.rtpack"' "byte-identical files whatever the thread count (--threads, --json, -q not recorded)"
# A 5.8 KB glTF keying 200 vertices at t = 33000 s asks for 990,001 frames
# (2.4 GB): past the expansion limit, exit 4 at once; --frames takes a count
# as asked.
python3 - "$T/keys.gltf" 33000 <<'PY'
import json, struct, base64, sys
n = 200
pos = b"".join(struct.pack("<3f", i * 0.01, (i % 2) * 0.01, 0) for i in range(n))
idx = b"".join(struct.pack("<3H", i, i + 1, i + 2) for i in range(n - 2))
idx += b"\0" * (-len(idx) % 4)
times = struct.pack("<2f", 0.0, float(sys.argv[2]))
tr = struct.pack("<6f", 0, 0, 0, 1, 0, 0)
buf = pos + idx + times + tr
o_idx, o_t, o_tr = len(pos), len(pos) + len(idx), len(pos) + len(idx) + 8
g = {"asset": {"version": "2.0"}, "scene": 0, "scenes": [{"nodes": [0]}], "nodes": [{"mesh": 0}],
     "meshes": [{"primitives": [{"attributes": {"POSITION": 0}, "indices": 1}]}],
     "buffers": [{"byteLength": len(buf), "uri": "data:application/octet-stream;base64," + base64.b64encode(buf).decode()}],
     "bufferViews": [{"buffer": 0, "byteOffset": 0, "byteLength": len(pos)},
                     {"buffer": 0, "byteOffset": o_idx, "byteLength": (n - 2) * 6},
                     {"buffer": 0, "byteOffset": o_t, "byteLength": 8},
                     {"buffer": 0, "byteOffset": o_tr, "byteLength": 24}],
     "accessors": [{"bufferView": 0, "componentType": 5126, "count": n, "type": "VEC3", "min": [0, 0, 0], "max": [(n - 1) * 0.01, 0.01, 0]},
                   {"bufferView": 1, "componentType": 5123, "count": (n - 2) * 3, "type": "SCALAR"},
                   {"bufferView": 2, "componentType": 5126, "count": 2, "type": "SCALAR", "min": [0], "max": [float(sys.argv[2])]},
                   {"bufferView": 3, "componentType": 5126, "count": 2, "type": "VEC3"}],
     "animations": [{"samplers": [{"input": 2, "output": 3}], "channels": [{"sampler": 0, "target": {"node": 0, "path": "translation"}}]}]}
open(sys.argv[1], "w").write(json.dumps(g))
PY
expect 4 "glTF whose key times ask for a million frames" "$RTPACK" compile "$T/keys.gltf" -o "$T/keys.rtpack"
grep_err "keys.gltf: sampling 990001 frames \\(33000 s at 30 fps\\) at 2.5 KiB a frame takes the scene past its expansion limit" "the limit message names the file and the frames"
check '[ $(wc -l < "$T/err") -eq 1 ] && [ ! -e "$T/keys.rtpack" ]' "one line, no output"
expect 0 "the same glTF at --frames 4" "$RTPACK" compile "$T/keys.gltf" --frames 4 -o "$T/keys.rtpack"

# Layers (--layer): a static triangle composed with the 12-frame rigid
# sample; the single-frame layer holds for every frame.
printf 'v 5 0 0\nv 6 0 0\nv 5 1 0\nf 1 2 3\n' > "$T/tri.obj"
expect 0 "compile with a layer" "$RTPACK" compile "$T/tri.obj" --layer "$input" -o "$T/layers.rtpack" --json
check 'python3 -c "import json; d=json.load(open(\"$T/out\")); assert d[\"frames\"]==12 and d[\"objects\"]==5 and d[\"classes\"][\"rigid\"]==3 and d[\"classes\"][\"static\"]==2, d"' "layers: objects of both, the animation's frames"
expect 0 "verify --source with the same layers" "$RTPACK" verify "$T/layers.rtpack" --source "$T/tri.obj" --layer "$input"
expect 0 "extract from layered sources" "$RTPACK" extract --layer "$T/tri.obj" --layer "$input" --frame 11 -o "$T/layer11.obj"
check '[ "$(grep -c "^f " "$T/layer11.obj")" -gt 1 ] && grep -q "^v 5 0 0" "$T/layer11.obj"' "extracted frame has every layer's triangles"
expect 3 "verify with a layer missing" "$RTPACK" verify "$T/layers.rtpack" --source "$input"
grep_err "source has 465 vertices x 12 frames, file has 468 x 12" "the missing layer shows in the counts"
expect 0 "sample rigid, 6 frames" "$RTPACK" sample rigid -o "$T/rigid6" --frames 6
expect 1 "layers of different frame counts refused" "$RTPACK" compile "$input" --layer "$(cat "$T/out")" -o "$T/bad.rtpack"
grep_err "layer .*6 frames where the layers before it have 12: animated layers need the same frame count" "frame-count mismatch names the layer"
check '[ $(wc -l < "$T/err") -eq 1 ] && [ ! -e "$T/bad.rtpack" ]' "one error line, no output"
# A point cache sampled every 2/30 s (PC2 sampleRate 2) beside the rigid
# sample's 1/30 s: refused.
python3 - "$T/tri.pc2" <<'PY'
import struct, sys
with open(sys.argv[1], "wb") as f:
    f.write(b"POINTCACHE2\0" + struct.pack("<iiffi", 1, 3, 0.0, 2.0, 12))
    for s in range(12):
        f.write(struct.pack("<9f", 5, 0, 0.01 * s, 6, 0, 0, 5, 1, 0))
PY
expect 1 "layers of different rates refused" "$RTPACK" compile "$input" --layer "$T/tri.obj:$T/tri.pc2" -o "$T/bad.rtpack"
grep_err "layer .*tri.pc2: a frame every 0.0666.* s where the layers before it have one every 0.0333.* s" "rate mismatch names the layer"
expect 0 "a base + cache layer" "$RTPACK" compile "$T/tri.obj" --layer "$T/tri.obj:$T/tri.pc2" --fps 15 -o "$T/cache-layer.rtpack" --json
check 'python3 -c "import json; d=json.load(open(\"$T/out\")); assert d[\"frames\"]==12 and d[\"classes\"][\"deforming\"]==1 and d[\"classes\"][\"static\"]==1, d"' "base + cache layer (':') deforms beside a static one"
expect 1 "an empty layer input refused" "$RTPACK" compile "$T/tri.obj" --layer "$T/tri.obj:" -o "$T/bad.rtpack"
grep_err "--layer .*empty input" "empty layer input message"
expect 1 "-o naming a layer's input refused" "$RTPACK" compile "$input" --layer "$T/tri.obj" -o "$T/tri.obj"
grep_err "is the input" "output-is-input message for a layer"
expect 0 "rtplay a source with a layer" "$RTPLAY" "$T/tri.obj" --layer "$input" -o "$T/img/lay_%d.png" --size 16x16 --frames 0-2
check '[ -s "$T/img/lay_0.png" ] && [ -s "$T/img/lay_2.png" ]' "rtplay renders the layered source's frames"
expect 0 "rtplay --reference with the layers" "$RTPLAY" "$T/layers.rtpack" -o "$T/img/layref_%d.png" --size 16x16 --frames 0-1 --reference "$T/tri.obj" --layer "$input" --json
check 'python3 -c "import json; d=json.load(open(\"$T/out\")); assert all(\"psnr_db\" in f for f in d[\"per_frame\"]), d"' "reference against the layered source"
expect 1 "rtplay --layer beside a compiled file" "$RTPLAY" "$T/layers.rtpack" --layer "$T/tri.obj" -o "$T/img/x.png" --size 8x8
grep_err "compiled already" "layers only with a source"

# Progress: only on a terminal. Here stderr is a file: compile writes its
# one summary line and nothing else (no carriage return, no escape), with
# --json or -q nothing at all.
expect 0 "compile, stderr not a terminal" "$RTPACK" compile "$input" -o "$T/rigid-p.rtpack"
check '[ $(wc -l < "$T/err") = 1 ] && ! grep -q $'"'"'[\r\033]'"'"' "$T/err" && grep -q "^rtpack: .*rigid-p.rtpack: " "$T/err"' "no progress line when stderr is not a terminal"
expect 0 "compile --json, stderr not a terminal" "$RTPACK" compile "$input" -o "$T/rigid-p.rtpack" --json
check '[ ! -s "$T/err" ]' "compile --json: stderr empty"
expect 0 "compile -q" "$RTPACK" compile "$input" -o "$T/rigid-p.rtpack" -q
check '[ ! -s "$T/err" ]' "compile -q: stderr empty"
# On a pseudo-terminal (script(1), where installed): the line appears,
# rewritten with \r, erased before the summary; -q and --json silence it.
if command -v script >/dev/null 2>&1 && script -q -c true /dev/null >/dev/null 2>&1; then
  "$RTPACK" sample cloth -o "$T/cloth" --frames 48 >/dev/null  # long enough (~1 s) for the line to appear
  script -q -c "'$RTPACK' compile '$T/cloth/cloth_%04d.obj' -o '$T/cloth.rtpack'" "$T/tty" >/dev/null 2>&1
  check 'grep -q $'"'"'\rrtpack: \(import\|classify\|encode\|hierarchies\|write\)'"'"' "$T/tty" && grep -q $'"'"'\r\033\[Krtpack: .*cloth.rtpack: '"'"' "$T/tty"' "progress line on a terminal, erased before the summary"
  script -q -c "'$RTPACK' compile '$T/cloth/cloth_%04d.obj' -o '$T/cloth.rtpack' -q" "$T/tty" >/dev/null 2>&1
  check '! grep -q "rtpack:" "$T/tty"' "compile -q on a terminal: no progress"
  script -q -c "'$RTPACK' compile '$T/cloth/cloth_%04d.obj' -o '$T/cloth.rtpack' --json 2>&1 >/dev/null" "$T/tty" >/dev/null 2>&1
  check '! grep -q "rtpack:" "$T/tty"' "compile --json on a terminal: no progress"
else
  echo "skipped: no script(1) for the terminal check"
fi
# A checksum-valid file whose last rigid transform is NaN (re-sealed by the
# fuzz tools' fuzz_reseal, built beside rtpack): refused by info, verify and
# rtplay with exit 3 naming the section (it used to verify "ok" and render blank).
RESEAL="$(dirname "$RTPACK")/fuzz_reseal"
if [ -x "$RESEAL" ]; then
  python3 - "$T/rigid.rtpack" "$T/nan_xf_raw.rtpack" "$RTPACK" <<'PY'
import json, struct, subprocess, sys
src, out, rtpack = sys.argv[1:4]
info = json.loads(subprocess.run([rtpack, "info", src, "--json"], capture_output=True, text=True, check=True).stdout)
sec = [s for s in info["sections"] if s["type"] == "TRANSFORMS"][0]
b = bytearray(open(src, "rb").read())
b[sec["offset"] + sec["bytes"] - 48 + 12:sec["offset"] + sec["bytes"] - 48 + 16] = struct.pack("<f", float("nan"))
open(out, "wb").write(b)
PY
  "$RESEAL" "$T/nan_xf_raw.rtpack" "$T/nan_xf.rtpack" >/dev/null 2>&1
  expect 3 "verify refuses a NaN rigid transform" "$RTPACK" verify "$T/nan_xf.rtpack"
  grep_err "TRANSFORMS" "the NaN transform's error names TRANSFORMS"
  check '[ $(wc -l < "$T/err") -eq 1 ]' "one error line"
  expect 3 "rtplay refuses a NaN rigid transform" "$RTPLAY" "$T/nan_xf.rtpack" -o "$T/img/nan_%04d.png" --size 8x8
  check '[ -z "$(ls "$T/img" 2>/dev/null | grep nan_)" ]' "no image from a refused file"
  # Frame 3's stored box shrunk by 1% at its top (+y, where only the moving
  # boxes reach; the static floor lies at its bottom): the file opens (the
  # box is finite, inside META.bounds and meets every object), but frame 3's
  # decoded vertices leave it: rtplay stops there with exit 3, frames 0-2
  # written, as verify does. Shrunk on x instead, the static floor leaves it,
  # which open refuses (static objects are checked against every frame's box
  # there, not per decoded frame).
  for axis in 1 0; do
    python3 - "$T/rigid.rtpack" "$T/box_raw$axis.rtpack" "$RTPACK" $axis <<'PY'
import json, struct, subprocess, sys
src, out, rtpack, axis = sys.argv[1], sys.argv[2], sys.argv[3], int(sys.argv[4])
info = json.loads(subprocess.run([rtpack, "info", src, "--json"], capture_output=True, text=True, check=True).stdout)
sec = [s for s in info["sections"] if s["type"] == "FRAME_BOUNDS"][0]
b = bytearray(open(src, "rb").read())
o = sec["offset"] + 3 * 24
lo = struct.unpack("<f", b[o + 4 * axis:o + 4 * axis + 4])[0]
hi = struct.unpack("<f", b[o + 12 + 4 * axis:o + 16 + 4 * axis])[0]
b[o + 12 + 4 * axis:o + 16 + 4 * axis] = struct.pack("<f", hi - 0.01 * (hi - lo))
open(out, "wb").write(b)
PY
    "$RESEAL" "$T/box_raw$axis.rtpack" "$T/box$axis.rtpack" >/dev/null 2>&1
  done
  expect 0 "a frame box shrunk where only moving objects reach still opens" "$RTPACK" info "$T/box1.rtpack"
  expect 3 "verify refuses frame 3 outside its box" "$RTPACK" verify "$T/box1.rtpack"
  expect 3 "rtplay refuses frame 3 outside its box" "$RTPLAY" "$T/box1.rtpack" -o "$T/img/box_%04d.ppm" --size 8x8
  grep_err "frame 3" "the error names frame 3"
  check '[ -e "$T/img/box_0002.ppm" ] && [ ! -e "$T/img/box_0003.ppm" ]' "frames before it written, none from it"
  expect 3 "a frame box that a static object leaves is refused at open" "$RTPACK" info "$T/box0.rtpack"
  grep_err "static object .* frame 3" "the error names the static object and the frame"
  # RAW frames of the twist: verify and rtplay scan each decoded frame once
  # (the box check is also the finite check) and still tell the two apart:
  # a NaN in frame 2 is FRAME_DATA's "not finite", a finite 1e30 FRAME_BOUNDS.
  expect 0 "sample twist" "$RTPACK" sample twist -o "$T/twist" --frames 4
  expect 0 "compile the twist with RAW frames" "$RTPACK" compile "$T/twist/twist.obj" "$T/twist/twist.pc2" -o "$T/twist_raw.rtpack" --encoding raw -q
  for val in nan 1e30; do
    python3 - "$T/twist_raw.rtpack" "$T/twist_${val}_raw.rtpack" "$RTPACK" $val <<'PY'
import json, struct, subprocess, sys
src, out, rtpack, val = sys.argv[1], sys.argv[2], sys.argv[3], float(sys.argv[4])
info = json.loads(subprocess.run([rtpack, "info", src, "--json"], capture_output=True, text=True, check=True).stdout)
sec = {s["type"]: s for s in info["sections"]}
b = bytearray(open(src, "rb").read())
rec = sec["FRAME_TABLE"]["offset"] + 2 * 32
off, size = struct.unpack("<QI", b[rec:rec + 12])
at = sec["FRAME_DATA"]["offset"] + off + 5 * 12 + 4   # frame 2, vertex 5, y
b[at:at + 4] = struct.pack("<f", val)
open(out, "wb").write(b)
PY
    "$RESEAL" "$T/twist_${val}_raw.rtpack" "$T/twist_$val.rtpack" >/dev/null 2>&1
  done
  expect 0 "a RAW NaN after frame 0 opens" "$RTPACK" info "$T/twist_nan.rtpack"
  expect 3 "verify refuses the RAW NaN" "$RTPACK" verify "$T/twist_nan.rtpack"
  grep_err "^rtpack: error: $T/twist_nan.rtpack: FRAME_DATA: frame 2: object 0: vertex 5: coordinate not finite$" "verify: the NaN named as not finite"
  expect 3 "rtplay refuses the RAW NaN" "$RTPLAY" "$T/twist_nan.rtpack" -o "$T/img/tn_%04d.ppm" --size 8x8
  grep_err "FRAME_DATA: frame 2: object 0: vertex 5: coordinate not finite$" "rtplay: the NaN named as not finite"
  check '[ -e "$T/img/tn_0001.ppm" ] && [ ! -e "$T/img/tn_0002.ppm" ]' "RAW NaN: frames before it written, none from it"
  expect 3 "verify refuses the RAW 1e30" "$RTPACK" verify "$T/twist_1e30.rtpack"
  grep_err "^rtpack: error: $T/twist_1e30.rtpack: FRAME_BOUNDS: frame 2: object 0: vertex 5 \([^,]*, 1e\+30, [^)]*\) outside the frame's box" "verify: 1e30 named as outside the box"
  expect 3 "rtplay refuses the RAW 1e30" "$RTPLAY" "$T/twist_1e30.rtpack" -o "$T/img/tb_%04d.ppm" --size 8x8
  grep_err "FRAME_BOUNDS: frame 2: object 0: vertex 5 \([^,]*, 1e\+30, [^)]*\) outside the frame's box" "rtplay: 1e30 named as outside the box"
fi
expect 0 "info" "$RTPACK" info "$T/rigid.rtpack"
check 'grep -q "rigid" "$T/out" && grep -q "static" "$T/out"' "info lists classes"
check '! grep -q NORMALS "$T/out"' "no NORMALS section by default"
expect 0 "compile --normals store" "$RTPACK" compile "$input" -o "$T/rigid-n.rtpack" --normals store
expect 0 "info with normals" "$RTPACK" info "$T/rigid-n.rtpack"
check 'grep -q NORMALS "$T/out"' "info lists the NORMALS section"
expect 0 "verify with normals" "$RTPACK" verify "$T/rigid-n.rtpack"
expect 0 "rtplay stored normals" "$RTPLAY" "$T/rigid-n.rtpack" -o "$T/imgn/frame_%04d.png" --frames 0-2 --size 32x24
expect 1 "bad --normals" "$RTPACK" compile "$input" -o "$T/rigid-x.rtpack" --normals maybe
grep_err "normals" "bad --normals named"
expect 0 "info --json" "$RTPACK" info "$T/rigid.rtpack" --json
check 'python3 -c "import json; d=json.load(open(\"$T/out\")); assert d[\"frames\"]==12"' "info --json parses"
expect 0 "verify" "$RTPACK" verify "$T/rigid.rtpack"
expect 0 "verify --source" "$RTPACK" verify "$T/rigid.rtpack" --source "$input"
expect 0 "extract" "$RTPACK" extract "$T/rigid.rtpack" --frame 5 -o "$T/f5.obj"
expect 0 "extract from source" "$RTPACK" extract "$input" --frame 5 -o "$T/s5.obj"
check '[ "$(grep -c "^f " "$T/f5.obj")" = "$(grep -c "^f " "$T/s5.obj")" ]' "extract: same triangle count from file and source"
expect 1 "extract frame out of range" "$RTPACK" extract "$T/rigid.rtpack" --frame 99 -o "$T/f99.obj"

# info lists the cameras: none for the rigid sample; a generated AFF scene's
# static view and its animated BART camera (keyframe set "camera").
expect 0 "info rigid" "$RTPACK" info "$T/rigid.rtpack"
check 'grep -q "^  cameras:   none$" "$T/out"' "info: no cameras"
expect 0 "info --json rigid" "$RTPACK" info "$T/rigid.rtpack" --json
check 'python3 -c "import json; assert json.load(open(\"$T/out\"))[\"cameras\"] == []"' "info --json: no cameras"
printf 'v from 0 0 5 at 0 0 0 up 0 1 0 angle 40\np 3 0 0 0 1 0 0 0 1 0\n' > "$T/cam.aff"
expect 0 "compile AFF with a view" "$RTPACK" compile "$T/cam.aff" -o "$T/cam.rtpack" -q
expect 0 "info with a camera" "$RTPACK" info "$T/cam.rtpack"
check 'grep -Eq "^    camera +fov 40 deg  eye \(0, 0, 5\)  target \(0, 0, 0\)$" "$T/out"' "info lists the camera, its fov, eye and target"
expect 0 "info --json with a camera" "$RTPACK" info "$T/cam.rtpack" --json
check 'python3 -c "import json; c=json.load(open(\"$T/out\"))[\"cameras\"]; assert c == [{\"name\": \"camera\", \"fov_deg\": 40, \"eye\": [0, 0, 5], \"target\": [0, 0, 0], \"up\": [0, 1, 0], \"animated\": False}], c"' "info --json cameras"
cat > "$T/camk.aff" <<'AFF'
v from 0 0 5 at 0 0 0 up 0 1 0 angle 30
a 0 1 2
p 3 0 0 0 1 0 0 0 1 0
k camera {
  transl 4 -1 0 0 0 0 0 0  0 0 0 0 0 0 0  1 4 0 0 0 0 0  2 4 0 0 0 0 0
  rot 4 -1 0 1 0 90 0 0 0  0 0 1 0 90 0 0 0  1 0 1 0 90 0 0 0  2 0 1 0 90 0 0 0
}
AFF
expect 0 "compile AFF with an animated camera" "$RTPACK" compile "$T/camk.aff" -o "$T/camk.rtpack" -q --frames 3
expect 0 "info --json animated camera" "$RTPACK" info "$T/camk.rtpack" --json
check 'python3 -c "import json; c=json.load(open(\"$T/out\"))[\"cameras\"]; assert len(c) == 1 and c[0][\"animated\"] is True and c[0][\"fov_deg\"] == 30, c"' "info --json: the animated camera is flagged"
expect 0 "info animated camera" "$RTPACK" info "$T/camk.rtpack"
check 'grep -q "(frame 0; animated)" "$T/out"' "info text flags the animated camera"
printf 'ply\nformat ascii 1.0\nelement vertex 3\nproperty float x\nproperty float y\nproperty float z\nelement face 2\nproperty list uchar int vertex_indices\nend_header\n0 0 0\n1 0 0\n0 1 0\n3 0 1 2\n2 0 1\n' > "$T/warn.ply"
expect 0 "rtplay on a source with an import warning" "$RTPLAY" "$T/warn.ply" -o "$T/warn.ppm" --size 8x8
grep_err "rtplay: warning: .*warn.ply: 1 faces with fewer than 3 vertices skipped" "rtplay prints the importer's warnings"
expect 1 "rtplay unknown camera lists the file's cameras" "$RTPLAY" "$T/cam.rtpack" -o "$T/cam_%d.ppm" --camera nope --size 8x8
grep_err "no camera named 'nope'; its cameras: 'camera'" "unknown camera: the names it knows"
expect 0 "rtplay --json names the stored camera" "$RTPLAY" "$T/cam.rtpack" -o "$T/cam_%d.ppm" --size 8x8 --json
check 'python3 -c "import json; assert json.load(open(\"$T/out\"))[\"summary\"][\"camera\"] == \"camera\""' "rtplay --json: the stored camera by name"

# Corrupt and truncated files: exit 3, message names the file.
cp "$T/rigid.rtpack" "$T/corrupt.rtpack"
printf '\xff' | dd of="$T/corrupt.rtpack" bs=1 seek=4000 conv=notrunc status=none
expect 3 "corrupt file refused" "$RTPACK" verify "$T/corrupt.rtpack"
grep_err "corrupt.rtpack" "corrupt file named"
head -c 1000 "$T/rigid.rtpack" > "$T/short.rtpack"
expect 3 "truncated file refused" "$RTPLAY" "$T/short.rtpack" -o "$T/img/%04d.png"
grep_err "truncated|shorter|file is" "truncation reported"

# rtplay: ranges keep the file's numbering; errors.
expect 0 "rtplay range" "$RTPLAY" "$T/rigid.rtpack" -o "$T/img/frame_%04d.png" --frames 3-5 --size 64x48
check '[ -f "$T/img/frame_0003.png" ] && [ -f "$T/img/frame_0005.png" ] && [ ! -e "$T/img/frame_0002.png" ] && [ ! -e "$T/img/frame_0006.png" ]' "frames 3-5 written as 0003..0005"
check '[ -z "$(ls "$T/img" | grep tmp)" ]' "no temporary image files left"
expect 0 "rtplay exr" "$RTPLAY" "$T/rigid.rtpack" -o "$T/img/frame_%04d.exr" --frames 0 --size 32x24
expect 0 "rtplay --json" "$RTPLAY" "$T/rigid.rtpack" -o "$T/img/j_%04d.png" --frames 0-1 --size 32x24 --json
check 'python3 -c "import json; s=json.load(open(\"$T/out\"))[\"summary\"]; assert s[\"frames\"]==2 and all(k in s for k in (\"ready_ms\",\"load_ms\",\"first_frame_ms\",\"decode_ms\",\"refit_ms\",\"trace_ms\",\"mrays_per_s\",\"peak_rss_bytes\"))"' "rtplay --json summary fields"
# The stored hierarchy is traced from the mapping at its start frame and
# copied for refit on the next: frames 1-2 reached that way must trace
# exactly as when play starts at frame 1 (hierarchy copied and refitted).
expect 0 "rtplay frames 0-2" "$RTPLAY" "$T/rigid.rtpack" -o "$T/img/b_%04d.ppm" --frames 0-2 --size 64x48 --json
cp "$T/out" "$T/from0.json"
expect 0 "rtplay frames 1-2" "$RTPLAY" "$T/rigid.rtpack" -o "$T/img/c_%04d.ppm" --frames 1-2 --size 64x48 --json
check 'python3 -c "import json; a=json.load(open(\"$T/from0.json\"))[\"per_frame\"]; b=json.load(open(\"$T/out\"))[\"per_frame\"]; k=lambda f: (f[\"frame\"], f[\"hits\"], f[\"sah_cost_ratio\"]); assert [k(f) for f in a[1:]] == [k(f) for f in b], (a, b)"' "borrowed start frame, then copy: same hits and SAH ratios"
check 'cmp -s "$T/img/b_0001.ppm" "$T/img/c_0001.ppm" && cmp -s "$T/img/b_0002.ppm" "$T/img/c_0002.ppm"' "borrowed start frame, then copy: same images"
# Keyframes (0-3, 4-7, 8-10, 11 here): each start frame is traced from the mapping,
# the frames after it from a copy; switching frees that copy (the sanitizer
# build fails the run on a leak).
# A tolerance coarser than the twist's triangles: the frames go on a finer
# grid (one warning line says so, --json reports grid_tolerance) and the
# file keeps one keyframe.
expect 0 "sample twist" "$RTPACK" sample twist -o "$T/twist" --frames 24
expect 0 "compile twist, coarse tolerance" "$RTPACK" compile "$T/twist/twist.obj" "$T/twist/twist.pc2" -o "$T/coarse.rtpack" --tolerance 1e-2rel --json
grep_err "warning: tolerance .*grid for" "coarse tolerance warns of the finer grid"
check '[ $(grep -c warning "$T/err") -eq 1 ]' "one warning line"
check 'python3 -c "import json; d=json.load(open(\"$T/out\")); assert d[\"grid_tolerance\"] < d[\"tolerance\"] / 3 and d[\"max_error\"] <= d[\"grid_tolerance\"] and d[\"hierarchies\"][0][\"keyframes\"] <= 2, d"' "grid_tolerance, max_error and keyframes"
# At the default tolerance the twist's rings (65 vertices) carry the row
# predictor: compile --json counts the blocks, info names the distance.
expect 0 "compile twist" "$RTPACK" compile "$T/twist/twist.obj" "$T/twist/twist.pc2" -o "$T/twist.rtpack" --json
check 'python3 -c "import json; d=json.load(open(\"$T/out\")); t=d[\"frame_types\"]; assert 0 < t[\"row_predicted\"] <= t[\"delta\"], t"' "compile --json counts row-predicted blocks"
expect 0 "info twist" "$RTPACK" info "$T/twist.rtpack"
check 'grep -q "rows of 65" "$T/out"' "info names the row distance"
expect 0 "compile rigid, several keyframes" "$RTPACK" compile "$input" -o "$T/rigidk.rtpack" --rebuild-threshold 1.02 --json
check 'python3 -c "import json; d=json.load(open(\"$T/out\")); assert d[\"hierarchies\"][0][\"keyframes\"] >= 2, d[\"hierarchies\"]"' "keyframes at K 1.02"
expect 0 "rtplay through keyframe switches" "$RTPLAY" "$T/rigidk.rtpack" -o "$T/img/k_%04d.ppm" --size 32x24
expect 1 "rtplay bad range" "$RTPLAY" "$T/rigid.rtpack" -o "$T/img/%04d.png" --frames 5-99
expect 1 "rtplay reversed range" "$RTPLAY" "$T/rigid.rtpack" -o "$T/img/%04d.png" --frames 5-3
expect 1 "rtplay unknown camera" "$RTPLAY" "$T/rigid.rtpack" -o "$T/img/%04d.png" --camera nosuchcam
grep_err "no camera named 'nosuchcam'; the file has no cameras" "unknown camera: the file has none"
grep_err "nosuchcam" "unknown camera named"
expect 1 "rtplay bad camera vector" "$RTPLAY" "$T/rigid.rtpack" -o "$T/img/%04d.png" --camera 1,2,3
expect 1 "rtplay pattern without %d" "$RTPLAY" "$T/rigid.rtpack" -o "$T/img/frame.png"
grep_err "frame number in the output path" "several frames need a %d"
check '[ ! -e "$T/img/frame.png" ]' "no image written for a refused pattern"
expect 0 "rtplay one frame to a plain path" "$RTPLAY" "$T/rigid.rtpack" -o "$T/img/one.png" --frames 4 --size 16x12
check '[ -s "$T/img/one.png" ]' "the one frame is written to the path as given"
expect 1 "rtplay --frames 1e3" "$RTPLAY" "$T/rigid.rtpack" -o "$T/img/%04d.png" --frames 1e3
expect 1 "rtplay empty -o" "$RTPLAY" "$T/rigid.rtpack" -o ""
long=$(printf 'd%.0s' $(seq 1 5000))
expect 1 "rtplay over-long output path" "$RTPLAY" "$T/rigid.rtpack" -o "$T/$long/%04d.png" --frames 0 --size 8x8
grep_err "longer than" "an over-long path is named as such"
expect 0 "rtplay --json names camera and traversal" "$RTPLAY" "$T/rigid.rtpack" -o "$T/img/cj_%04d.ppm" --frames 0-1 --size 16x12 --json --accel wide --packet 8x8
check 'python3 -c "import json; s=json.load(open(\"$T/out\"))[\"summary\"]; assert s[\"camera\"]==\"auto\" and s[\"traversal\"]==\"bvh8 8x8\", s"' "rtplay --json camera auto, traversal bvh8 8x8"
expect 0 "rtplay --stats names the camera" "$RTPLAY" "$T/rigid.rtpack" -o "$T/img/cs_%04d.ppm" --frames 0 --size 16x12 --stats --camera 0,0,5,0,0,0,0,1,0,40
grep_err "camera explicit" "rtplay --stats camera line"
expect 1 "rtplay bad size" "$RTPLAY" "$T/rigid.rtpack" -o "$T/img/%04d.png" --size 0x10
mkdir -p "$T/ro"; chmod 555 "$T/ro"
if [ "$(id -u)" != 0 ]; then
  expect 2 "rtplay unwritable output" "$RTPLAY" "$T/rigid.rtpack" -o "$T/ro/%04d.png" --frames 0 --size 8x8
else
  touch "$T/notadir"
  expect 2 "rtplay unwritable output" "$RTPLAY" "$T/rigid.rtpack" -o "$T/notadir/%04d.png" --frames 0 --size 8x8
fi
expect 5 "rtplay unsupported image extension" "$RTPLAY" "$T/rigid.rtpack" -o "$T/img/%04d.nosuchformat" --frames 0 --size 8x8

# Shading modes with secondary rays, runtime rebuild policies, the reference.
for sh in normal depth ao shadow; do
  expect 0 "rtplay --shade $sh" "$RTPLAY" "$T/rigid.rtpack" -o "$T/img/$sh-%04d.png" --frames 2 --size 48x36 --shade $sh
done
expect 1 "rtplay unknown shade" "$RTPLAY" "$T/rigid.rtpack" -o "$T/img/%04d.png" --shade phong
for acc in wide; do
  expect 0 "rtplay --accel $acc" "$RTPLAY" "$T/rigid.rtpack" -o "$T/img/w-%04d.png" --frames 0-2 --size 32x24 --accel $acc --shade ao
done
for pol in never every:1 every:5 auto:1.1 keyframes; do
  expect 0 "rtplay --rebuild $pol" "$RTPLAY" "$T/rigid.rtpack" -o "$T/img/rb-%04d.png" --size 32x24 --rebuild $pol --json
done
expect 1 "rtplay bad rebuild policy" "$RTPLAY" "$T/rigid.rtpack" -o "$T/img/%04d.png" --rebuild sometimes
expect 0 "rtplay --reference" "$RTPLAY" "$T/rigid.rtpack" -o "$T/img/ref-%04d.png" --size 48x36 --frames 0-3 --json --reference "$input"
check 'python3 -c "import json; s=json.load(open(\"$T/out\"))[\"summary\"]; v=s[\"psnr_db_min\"]; assert v is None or v > 40, s"' "reference PSNR above 40 dB at the default tolerance"
expect 1 "rtplay --reference without sources" "$RTPLAY" "$T/rigid.rtpack" -o "$T/img/%04d.png" --reference

# verify and --reference re-sample a source with the options recorded at compile time.
expect 0 "sample skinned" "$RTPACK" sample skinned -o "$T/sk"
sk=$(cat "$T/out")
expect 0 "compile skinned --frames 5" "$RTPACK" compile "$sk" --frames 5 -o "$T/sk.rtpack" -q
expect 0 "verify uses the recorded --frames" "$RTPACK" verify "$T/sk.rtpack" --json --source "$sk"
check 'python3 -c "import json; d=json.load(open(\"$T/out\")); assert d[\"frames\"]==5 and d[\"result\"]==\"ok\" and d[\"rms_error\"]<=d[\"max_error\"]"' "verify --json: 5 frames, ok, rms <= max"
expect 0 "reference uses the recorded --frames" "$RTPLAY" "$T/sk.rtpack" -o "$T/img/sk-%04d.png" --size 32x24 --frames 0-1 --reference "$sk"

# Topology-changing objects: classified, stored per frame, rebuilt and traced every frame.
python3 - "$T" <<'PY'
import sys
d = sys.argv[1]
for f in range(4):
    with open('%s/grow_%04d.obj' % (d, f), 'w') as o:
        o.write('o floor\nv -3 -1 -3\nv 3 -1 -3\nv 3 -1 3\nv -3 -1 3\nf 1 2 3\nf 1 3 4\no grow\n')
        for i in range(f + 2):
            o.write('v %g 0 0\nv %g 1 0\n' % (i * 0.5 - 1, i * 0.5 - 1))
        for i in range(f + 1):
            a = 5 + 2 * i
            o.write('f %d %d %d\nf %d %d %d\n' % (a, a + 2, a + 1, a + 1, a + 2, a + 3))
    with open('%s/only_%04d.obj' % (d, f), 'w') as o:
        for i in range(f + 3):
            o.write('v %g 0 0\n' % i)
        for i in range(f + 1):
            o.write('f %d %d %d\n' % (i + 1, i + 2, i + 3) if False else 'v %g 1 0\nf %d %d %d\n' % (i, i + 1, i + 2, f + 4 + i))
PY
expect 0 "compile topology-changing" "$RTPACK" compile "$T/grow_%04d.obj" -o "$T/grow.rtpack" --json
check 'python3 -c "import json; d=json.load(open(\"$T/out\")); assert d[\"classes\"][\"topology-changing\"]==1 and d[\"classes\"][\"static\"]==1"' "topology-changing object classified"
expect 0 "rtplay topology-changing" "$RTPLAY" "$T/grow.rtpack" -o "$T/img/g-%04d.png" --size 64x48 --json
check 'python3 -c "import json; h=[f[\"hits\"] for f in json.load(open(\"$T/out\"))[\"per_frame\"]]; assert h==sorted(h) and h[-1]>h[0], h"' "the growing object is traced every frame (hits grow)"
expect 0 "compile topology-only scene" "$RTPACK" compile "$T/only_%04d.obj" -o "$T/only.rtpack" -q
expect 0 "rtplay topology-only scene" "$RTPLAY" "$T/only.rtpack" -o "$T/img/o-%04d.png" --size 32x24

# ---- Source files and the file system (issue 17) ----------------------------
mkdir -p "$T/fs"
printf 'v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 3\n' > "$T/fs/a.obj"
printf 'v 0 0 0\nv 1 0 0\nv 0 2 0\nf 1 2 3\n' > "$T/fs/b.obj"
# F11: an output that is one of the inputs (same inode, whatever the name) is refused.
cp "$T/fs/b.obj" "$T/fs/keep.obj"
expect 1 "compile -o one of its inputs" "$RTPACK" compile "$T/fs/a.obj" "$T/fs/b.obj" -o "$T/fs/b.obj"
grep_err "b.obj.*is the input" "same-file refusal names the input"
check 'cmp -s "$T/fs/b.obj" "$T/fs/keep.obj"' "the input is left as it was"
expect 0 "compile two frames" "$RTPACK" compile "$T/fs/a.obj" "$T/fs/b.obj" -o "$T/fs/ab.rtpack" -q
ln "$T/fs/ab.rtpack" "$T/fs/hard.obj"
cp "$T/fs/ab.rtpack" "$T/fs/ab.keep"
expect 1 "extract -o a hard link to the input" "$RTPACK" extract "$T/fs/ab.rtpack" --frame 1 -o "$T/fs/hard.obj"
check 'cmp -s "$T/fs/ab.rtpack" "$T/fs/ab.keep"' "the .rtpack is left as it was"
expect 1 "extract -o the input under another spelling" "$RTPACK" extract "$T/fs/ab.rtpack" --frame 1 -o "$T/fs/../fs/ab.rtpack"
cp "$T/fs/a.obj" "$T/fs/seq_0.obj"; cp "$T/fs/b.obj" "$T/fs/seq_1.obj"
expect 1 "compile -o a file its pattern expands to" "$RTPACK" compile "$T/fs/seq_%d.obj" -o "$T/fs/seq_1.obj"
expect 0 "extract frame 1 of 2" "$RTPACK" extract "$T/fs/ab.rtpack" --frame 1 -o "$T/fs/f1.obj"
check 'head -1 "$T/fs/f1.obj" | grep -q "frame 1 of 2"' "extract from a .rtpack writes the real frame number and count"
# F18/F19: only regular files are read; a FIFO never blocks.
mkdir "$T/fs/dir.obj"
expect 2 "a directory as input" "$RTPACK" compile "$T/fs/dir.obj" -o "$T/fs/x.rtpack"
grep_err "dir.obj: not a regular file" "directory: 'not a regular file' naming it"
mkfifo "$T/fs/fifo.obj" "$T/fs/fifo.rtpack" "$T/fs/fifo.aff"
expect 2 "a FIFO as input (no hang)" timeout 20 "$RTPACK" compile "$T/fs/fifo.obj" -o "$T/fs/x.rtpack"
grep_err "fifo.obj: not a regular file" "FIFO: 'not a regular file' naming it"
# The .rtpack reader itself opens through the same gate (rtp_open_regular):
# a FIFO or a directory never blocks, for every tool that maps a .rtpack.
mkdir "$T/fs/dir.rtpack"
for p in fifo dir; do
  expect 2 "info on a $p (no hang)" timeout 20 "$RTPACK" info "$T/fs/$p.rtpack"
  grep_err "^rtpack: error: $T/fs/$p.rtpack: not a regular file$" "info on a $p: message"
  expect 2 "verify on a $p (no hang)" timeout 20 "$RTPACK" verify "$T/fs/$p.rtpack"
  grep_err "^rtpack: error: $T/fs/$p.rtpack: not a regular file$" "verify on a $p: message"
  expect 2 "rtplay on a $p (no hang)" timeout 20 "$RTPLAY" "$T/fs/$p.rtpack" -o "$T/fs/x.png"
  grep_err "^rtplay: error: $T/fs/$p.rtpack: not a regular file$" "rtplay on a $p: message"
done
printf 'i 0 fifo.aff\n' > "$T/fs/incl.aff"
expect 2 "an AFF include that is a FIFO (no hang)" timeout 20 "$RTPACK" compile "$T/fs/incl.aff" -o "$T/fs/x.rtpack"
grep_err "fifo.aff: not a regular file" "AFF include FIFO named"
# F15: a 123-byte AFF asking for 1M frames of a keyframed sphere (1.8 GB of
# positions) is refused at once with exit 4; an explicit --frames is taken as asked.
printf 'a 0 1 1048576\nk n { transl 4 0 0 0 0 0 0 0 1 1 0 0 0 0 0 2 2 0 0 0 0 0 3 3 0 0 0 0 0 }\nx n { s 0 0 0 1 c 0 0 0 1 0 1 0 1 }\n' > "$T/fs/bomb.aff"
check '[ $(wc -c < "$T/fs/bomb.aff") = 123 ]' "the AFF bomb is 123 bytes"
expect 4 "an AFF whose frames expand past the limit" timeout 20 "$RTPACK" compile "$T/fs/bomb.aff" -o "$T/fs/x.rtpack"
grep_err "^rtpack: error: $T/fs/bomb.aff: sampling 1048576 frames at 2.0 KiB a frame \(positions and transform evaluations\) takes the scene past its expansion limit of 64 MiB \(64 MiB \+ 2 KiB per byte of the 123 bytes of distinct files read\); --frames N samples N frames as asked$" "expansion limit message"
check '[ $(wc -l < "$T/err") = 1 ]' "expansion limit: one line"
expect 0 "the same AFF with --frames 3" "$RTPACK" compile "$T/fs/bomb.aff" -o "$T/fs/x.rtpack" -q --frames 3
# F24: option values.
expect 1 "compile -o ''" "$RTPACK" compile "$T/fs/a.obj" -o ''
expect 1 "compile --frames 1e3" "$RTPACK" compile "$T/fs/a.obj" -o "$T/fs/x.rtpack" --frames 1e3
# F13: a scene wider than FLT_MAX is refused, not stored with an infinite tolerance.
printf 'v -3e38 0 0\nv 3e38 0 0\nv 0 1 0\nf 1 2 3\n' > "$T/fs/wide0.obj"
printf 'v -3e38 0 0\nv 3e38 0 0\nv 0 2 0\nf 1 2 3\n' > "$T/fs/wide1.obj"
expect 3 "extent beyond FLT_MAX" "$RTPACK" compile "$T/fs/wide0.obj" "$T/fs/wide1.obj" -o "$T/fs/wide.rtpack"
grep_err "not finite in float" "extent message"
check '[ ! -e "$T/fs/wide.rtpack" ]' "no output for a scene wider than FLT_MAX"
# A killed writer's temporary (its pid is gone) is removed by the next write of the same path; a live one is kept.
sh -c 'exit 0' & dead=$!; wait $dead
touch "$T/fs/ab.rtpack.tmp.$dead" "$T/fs/ab.rtpack.tmp.$$" "$T/fs/ab.rtpack.tmp.x1"
expect 0 "compile over stale temporaries" "$RTPACK" compile "$T/fs/a.obj" "$T/fs/b.obj" -o "$T/fs/ab.rtpack" -q
check '[ ! -e "$T/fs/ab.rtpack.tmp.$dead" ] && [ -e "$T/fs/ab.rtpack.tmp.$$" ] && [ -e "$T/fs/ab.rtpack.tmp.x1" ]' "stale temporary removed, live and foreign ones kept"
# F17/F16/F24: glTF buffer URIs stay in the glTF's folder; accessor numbers are checked before allocating.
mkdir -p "$T/fs/g/sub"
python3 - "$T/fs/g" <<'PY'
import json, struct, sys
d = sys.argv[1]
tri = struct.pack('<9f', 0, 0, 0, 1, 0, 0, 0, 1, 0)
open(d + '/secret.bin', 'wb').write(tri)
open(d + '/sub/in.bin', 'wb').write(tri)
def gltf(name, uri, acc={}, view={}):
    a = {"bufferView": 0, "componentType": 5126, "count": 3, "type": "VEC3"}; a.update(acc)
    v = {"buffer": 0, "byteLength": 36}; v.update(view)
    open(d + '/sub/' + name, 'w').write(json.dumps({"asset": {"version": "2.0"}, "scene": 0, "scenes": [{"nodes": [0]}],
        "nodes": [{"mesh": 0}], "meshes": [{"primitives": [{"attributes": {"POSITION": 0}}]}], "accessors": [a],
        "bufferViews": [v], "buffers": [{"byteLength": 36, "uri": uri}]}))
gltf('ok.gltf', 'in.bin')
gltf('up.gltf', '../secret.bin')
gltf('abs.gltf', d + '/secret.bin')
gltf('dev.gltf', '../../../../../../../../dev/zero')
gltf('link.gltf', 'link.bin')
gltf('neg_acc.gltf', 'in.bin', {"byteOffset": -12})
gltf('neg_view.gltf', 'in.bin', {}, {"byteOffset": -12})
gltf('huge.gltf', 'in.bin', {"count": 2**31})
PY
ln -s ../secret.bin "$T/fs/g/sub/link.bin"
expect 0 "glTF buffer inside its folder" "$RTPACK" compile "$T/fs/g/sub/ok.gltf" -o "$T/fs/g.rtpack" -q
expect 3 "glTF buffer URI ../" "$RTPACK" compile "$T/fs/g/sub/up.gltf" -o "$T/fs/g.rtpack"
grep_err "up.gltf: buffer URI '../secret.bin' lies outside" "outside URI named"
expect 3 "glTF absolute buffer URI" "$RTPACK" compile "$T/fs/g/sub/abs.gltf" -o "$T/fs/g.rtpack"
expect 3 "glTF buffer URI to a device" "$RTPACK" compile "$T/fs/g/sub/dev.gltf" -o "$T/fs/g.rtpack"
expect 3 "glTF buffer through a symbolic link out of the folder" "$RTPACK" compile "$T/fs/g/sub/link.gltf" -o "$T/fs/g.rtpack"
expect 0 "--allow-outside-uris follows ../" "$RTPACK" compile "$T/fs/g/sub/up.gltf" -o "$T/fs/g.rtpack" -q --allow-outside-uris
expect 2 "--allow-outside-uris still reads regular files only" "$RTPACK" compile "$T/fs/g/sub/dev.gltf" -o "$T/fs/g.rtpack" --allow-outside-uris
grep_err "not a regular file" "device refused as not a regular file"
expect 3 "glTF accessor byteOffset -12" "$RTPACK" compile "$T/fs/g/sub/neg_acc.gltf" -o "$T/fs/g.rtpack"
grep_err "accessor 0: byteOffset -12" "negative accessor byteOffset named"
expect 3 "glTF bufferView byteOffset -12" "$RTPACK" compile "$T/fs/g/sub/neg_view.gltf" -o "$T/fs/g.rtpack"
expect 3 "glTF accessor count 2^31 (invalid, not out of memory)" "$RTPACK" compile "$T/fs/g/sub/huge.gltf" -o "$T/fs/g.rtpack"
# F20/F21: under an address-space limit, exit 4 with one clear line (skipped where ulimit -v
# cannot be used, e.g. sanitizer builds that reserve terabytes of shadow memory).
if bash -c 'ulimit -v 400000; "$0" --version >/dev/null 2>&1 && exit 0; exit 1' "$RTPACK" 2>/dev/null; then
  expect 4 "compile under ulimit -v: worker threads" bash -c 'ulimit -v 150000; exec "$0" compile "$1" -o "$2" -q --threads 200' "$RTPACK" "$T/fs/a.obj" "$T/fs/lim.rtpack"
  grep_err "out of memory: cannot start 200 worker threads" "thread start failure message"
  expect 4 "rtplay under ulimit -v: worker threads" bash -c 'ulimit -v 150000; exec "$0" "$1" -o "$2" --threads 200' "$RTPLAY" "$T/fs/ab.rtpack" "$T/fs/lim-%d.png"
  if "$RTPLAY" "$T/fs/ab.rtpack" -o "$T/fs/probe-%d.exr" --frames 0 >/dev/null 2>&1; then
    for lim in 150000 300000 450000 500000 550000; do
      bash -c 'ulimit -v $3; exec "$0" "$1" -o "$2" --frames 0 --threads 1' "$RTPLAY" "$T/fs/ab.rtpack" "$T/fs/lim-%d.exr" $lim >/dev/null 2>"$T/err"
      rc=$?
      check '[ $rc = 0 ] || { [ $rc = 4 ] && [ $(wc -l < "$T/err") -le 3 ] && grep -q "rtplay: error" "$T/err"; }' "rtplay EXR under ulimit -v $lim: exit 0 or 4 with an error line (got $rc)"
    done
  fi
else
  echo "skipped: ulimit -v cannot be used here"
fi
# F23: a .rtpack truncated while rtplay has it mapped: exit 3 naming the file, no SIGBUS.
cp "$T/rigid.rtpack" "$T/fs/trunc.rtpack"
"$RTPLAY" "$T/fs/trunc.rtpack" -o "$T/fs/tr-%04d.ppm" --size 512x512 --threads 1 >/dev/null 2>"$T/err" &
pid=$!
for i in $(seq 1 500); do grep -q trunc.rtpack /proc/$pid/maps 2>/dev/null && break; sleep 0.01; done
truncate -s 4096 "$T/fs/trunc.rtpack"
wait $pid
rc=$?
if [ $rc = 0 ]; then echo "skipped: rtplay ended before the file was truncated"; else
  check '[ $rc = 3 ] && grep -q "trunc.rtpack: the file was truncated" "$T/err"' "truncated while mapped: exit 3 naming the file (got $rc)"
fi

echo "$pass passed, $fail failed"
[ "$fail" = 0 ]
