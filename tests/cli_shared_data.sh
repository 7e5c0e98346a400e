#!/usr/bin/env bash
# cli_shared_data.sh - acceptance on the third-party scenes in SHARED_DATA.
#
# Every mesh file (*.gltf *.glb *.drc *.ply *.obj *.js) under skinned/, morph/,
# rigid/, draco/ and static/:
#   - `rtpack compile F -o X.rtpack --json` exits 0; triangles and vertices
#     equal MANIFEST.md's counts (OBJ: the manifest counts `v` lines, rtpack
#     keeps the referenced vertices, so the expected vertex count is the
#     number of distinct vertices the faces use, computed here); a file the
#     manifest lists as static has 1 frame and only static objects; an
#     animated rigid/ file has a rigid object and no deforming one; an
#     animated skinned/ or morph/ file has a deforming object;
#   - `rtpack verify X.rtpack --source F` exits 0;
#   - `rtplay X.rtpack -o img/%04d.png --frames 0 --size 64x48` exits 0 and
#     writes img/0000.png (a PNG).
#   Draco point clouds (manifest: 0 triangles) are refused: exit 5, "no faces"
#   on stderr, no output file.
# The sequences BART kitchen and robots (--frames 8) and md2 sydney: compile
# with the manifest's counts (sydney: its 198 frames), `rtpack info` lists the
# classes (BART: and a CAMERAS section), verify --source, rtplay frame 0
# (through the file's first camera when it has one).
# Usage: cli_shared_data.sh RTPACK RTPLAY SHARED_DATA
set -u
RTPACK=$1 RTPLAY=$2 SHARED=${3:-}
if [ -z "$SHARED" ] || [ ! -d "$SHARED" ]; then
  echo "skipped: shared data '${SHARED}' does not exist"
  echo "0 passed, 0 failed"
  exit 0
fi
T=$(mktemp -d "${TMPDIR:-/tmp}/rtpack-shared.XXXXXX")
trap 'rm -rf "$T"' EXIT
pass=0 fail=0
failed_cases="" cur=setup
ok() { pass=$((pass+1)); }
bad() { fail=$((fail+1)); echo "FAIL: $*"; failed_cases="$failed_cases $cur"; }

# MANIFEST.md's scene table -> file<TAB>triangles<TAB>vertices<TAB>kind<TAB>frames
# kind: static | animated (the "frames / animation" column names an animation
# with a non-zero duration, or vertex frames); frames: "N vertex frames" or -.
python3 - "$SHARED/MANIFEST.md" >"$T/manifest.tsv" <<'PY'
import re, sys
section = None
for line in open(sys.argv[1], encoding='utf-8'):
    if line.startswith('## '):
        section = line.strip()
    if section != '## Scenes' or not line.startswith('| `'):
        continue
    cells = [c.strip() for c in line.strip().strip('|').split('|')]
    if len(cells) < 7:
        continue
    name, tris, verts, anim = cells[0].strip('`'), cells[4], cells[5], cells[6]
    m = re.search(r'max dur ([0-9.]+)s', anim)
    vf = re.search(r'(\d+) vertex frames', anim)
    animated = (m and float(m.group(1)) > 0) or vf or re.search(r'\d+ frames', anim)
    print('\t'.join([name, tris, verts, 'animated' if animated else 'static', vf.group(1) if vf else '-']))
PY
if [ -s "$T/manifest.tsv" ]; then ok; else bad "MANIFEST.md has no scene table rows"; fi
# manifest REL FIELD(2=triangles 3=vertices 4=kind 5=frames): empty when not listed
manifest() { awk -F'\t' -v f="$1" -v k="$2" '$1 == f { print $k; exit }' "$T/manifest.tsv"; }

# compile_case REL [compile options...]: compile, check counts and classes
# against the manifest, verify against the source, render frame 0.
compile_case() {
  local rel=$1; shift
  local f="$SHARED/$rel" x="$T/x.rtpack"
  cur=$rel
  rm -rf "$x" "$T/img"
  local rc
  "$RTPACK" compile "$f" -o "$x" --json "$@" >"$T/json" 2>"$T/err"
  rc=$?
  if [ "$rc" != 0 ]; then bad "$rel: compile exit $rc: $(grep -v warning "$T/err" | head -1)"; return; fi
  ok
  local mt mv kind mf want_v
  mt=$(manifest "$rel" 2) mv=$(manifest "$rel" 3) kind=$(manifest "$rel" 4) mf=$(manifest "$rel" 5)
  want_v=$mv
  case $rel in
    *.obj) want_v=$(python3 - "$f" <<'PY'
import sys
nv, used = 0, set()
for line in open(sys.argv[1], errors='replace'):
    p = line.split()
    if not p: continue
    if p[0] == 'v': nv += 1
    elif p[0] == 'f':
        for c in p[1:]:
            i = int(c.split('/')[0])
            used.add(i - 1 if i > 0 else nv + i)
print(len(used))
PY
) ;;
  esac
  local dir=${rel%%/*}
  if python3 - "$T/json" "${mt:-}" "${want_v:-}" "${kind:-}" "${mf:-}" "$dir" "$*" >"$T/chk" <<'PY'
import json, sys
d = json.load(open(sys.argv[1]))
mt, mv, kind, mf, cat, opts = sys.argv[2:8]
c = d['classes']
errs = []
if mt.isdigit() and d['triangles'] != int(mt):
    errs.append('triangles %d, manifest %s' % (d['triangles'], mt))
if mv.isdigit() and d['vertices'] != int(mv):
    errs.append('vertices %d, expected %s' % (d['vertices'], mv))
if mf.isdigit() and '--frames' not in opts and d['frames'] != int(mf):
    errs.append('frames %d, manifest %s' % (d['frames'], mf))
if kind == 'static' and (d['frames'] != 1 or c['static'] != d['objects']):
    errs.append('manifest says static: frames %d, classes %s' % (d['frames'], c))
if kind == 'animated' and cat == 'rigid' and (c['rigid'] < 1 or c['deforming'] or c['topology-changing']):
    errs.append('animated rigid scene classified %s' % c)
if kind == 'animated' and cat in ('skinned', 'morph') and c['deforming'] < 1:
    errs.append('animated %s scene has no deforming object: %s' % (cat, c))
status = '; '.join(errs) if errs else ('matches the manifest' if mt else 'not in the manifest')
print('%s; %d objects, %d triangles, %d vertices, %d frames; %s' % (
    status, d['objects'], d['triangles'], d['vertices'], d['frames'],
    ', '.join('%s %d' % kv for kv in c.items() if kv[1])))
sys.exit(1 if errs else 0)
PY
  then ok; else bad "$rel: $(cat "$T/chk")"; fi
  "$RTPACK" verify "$x" --source "$f" "$@" >"$T/out" 2>"$T/err"
  rc=$?
  if [ "$rc" = 0 ]; then ok; else bad "$rel: verify --source exit $rc: $(grep -v warning "$T/err" | head -1)"; fi
  if "$RTPLAY" "$x" -o "$T/img/%04d.png" --frames 0 --size 64x48 >"$T/out" 2>"$T/err" &&
     [ "$(head -c 8 "$T/img/0000.png" 2>/dev/null | od -An -tx1 | tr -d ' \n')" = 89504e470d0a1a0a ]; then ok; else
    bad "$rel: rtplay frame 0: $(head -1 "$T/err")"; fi
  echo "  $rel: $(cat "$T/chk")"
}

# Draco point clouds: refused as "no faces", exit 5, nothing written.
point_cloud_case() {
  local rel=$1 f="$SHARED/$1" x="$T/pc.rtpack"
  cur=$rel
  rm -f "$x"
  "$RTPACK" compile "$f" -o "$x" --json >"$T/out" 2>"$T/err"
  local rc=$?
  if [ "$rc" = 5 ] && grep -q "no faces" "$T/err" && [ ! -e "$x" ]; then ok; echo "  $rel: point cloud refused (exit 5)"; else
    bad "$rel: point cloud: exit $rc, want 5 with 'no faces': $(head -1 "$T/err")"; fi
}

n_files=0
while IFS= read -r rel; do
  n_files=$((n_files+1))
  if [ "${rel##*.}" = drc ] && [ "$(manifest "$rel" 2)" = 0 ]; then point_cloud_case "$rel"; continue; fi
  compile_case "$rel"
done < <(cd "$SHARED" && find skinned morph rigid draco static -type f \
           \( -name '*.gltf' -o -name '*.glb' -o -name '*.drc' -o -name '*.ply' -o -name '*.obj' -o -name '*.js' \) 2>/dev/null | LC_ALL=C sort)
if [ "$n_files" -gt 0 ]; then ok; else bad "no mesh files found under $SHARED"; fi

# Sequences.
seq_case() {
  local rel=$1; shift
  compile_case "$rel" "$@"
  local x="$T/x.rtpack"
  [ -f "$x" ] || return
  if "$RTPACK" info "$x" >"$T/info" 2>"$T/err" && grep -q "classes:" "$T/info" &&
     grep -qE "(static|rigid|deforming) " "$T/info"; then ok; else bad "$rel: info does not list classes"; fi
  case $rel in
    *.aff) if awk '$1 == "CAMERAS" && $2 > 0 { found = 1 } END { exit !found }' "$T/info"; then ok; else
             bad "$rel: info shows no CAMERAS section (BART scenes have a camera)"; fi
           if grep -Eq "^    camera +fov [0-9.]+ deg" "$T/info"; then ok; else
             bad "$rel: info does not list the camera"; fi ;;
  esac
}
cur=sequences
if [ -d "$SHARED/sequences" ]; then
  seq_case sequences/BART-kitchen/aff/kitchen.aff --frames 8
  seq_case sequences/BART-robots/aff/Robot.aff --frames 8
  seq_case sequences/md2-sydney/sydney.md2
else
  bad "$SHARED/sequences is missing"
fi

# rtplay --reference re-samples a glTF source exactly as compile did: at
# --fps 13.3 CesiumMan's 2 s give 28 frames 1/13.3 s apart, not 2/27 s (the
# step of frames forced to the file's count), so a lossless file matches its
# source at every frame (it drifted from 166 dB to 37 dB on Fox before).
cur=reference
cm="$SHARED/skinned/CesiumMan/glTF_Binary/CesiumMan.glb"
if [ -f "$cm" ]; then
  if "$RTPACK" compile "$cm" -o "$T/cm.rtpack" --tolerance 0 --fps 13.3 -q 2>"$T/err"; then ok; else bad "compile CesiumMan --fps 13.3: $(head -1 "$T/err")"; fi
  "$RTPLAY" "$T/cm.rtpack" -o "$T/img/cm-%04d.ppm" --size 64x48 --frames 20-27 --reference "$cm" 2>"$T/err" >/dev/null
  psnr=$(sed -n 's/.*reference: PSNR min \([0-9.]*\) dB.*/\1/p' "$T/err")
  if [ -n "$psnr" ] && python3 -c "import sys; sys.exit(0 if float('$psnr') > 100 else 1)"; then ok; else bad "reference PSNR of a lossless file: '${psnr}' dB ($(tail -1 "$T/err"))"; fi
else
  bad "$cm is missing"
fi

[ -n "$failed_cases" ] && echo "failing cases:$(echo "$failed_cases" | tr ' ' '\n' | sort -u | tr '\n' ' ')"
echo "$pass passed, $fail failed"
[ "$fail" = 0 ]
