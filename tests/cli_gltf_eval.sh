#!/usr/bin/env bash
# cli_gltf_eval.sh - acceptance of glTF evaluation: `rtpack extract` of skinned
# (and morphed) glTF files matches tests/gltf_eval.py, an independent
# stdlib-only evaluator written from the glTF 2.0 spec, at the same time, to
# 1e-4 of the frame's bounding-box diagonal, vertex by vertex per object (or
# as triangle sets when the vertex order differs).
#
# Frame N of rtpack's default sampling (30 fps) is at t = t0 + N/30, t0 = the
# animation's first key time; `gltf_eval.py --frame N` uses the same rule.
#
# Inputs: glTF files written by this script with Python (a two-joint skinned
# cylinder and variants: interleaved GLB with normalized weights and
# CUBICSPLINE/STEP, three joints over two JOINTS/WEIGHTS sets, skin + sparse
# morph targets, an external buffer with a percent-encoded URI, instance
# order and node animation under and beside a skin), and the
# shared CesiumMan (.gltf and .glb), simple_skin, unassigned-skeleton, and the
# morph / node-animation samples AnimatedMorphCube, SimpleMorph, BoxAnimated,
# InterpolationTest (skipped when SHARED_DATA is absent).
# Usage: cli_gltf_eval.sh RTPACK RTPLAY [SHARED_DATA]
set -u
RTPACK=$1 RTPLAY=$2 SHARED=${3:-}
HERE=$(cd "$(dirname "$0")" && pwd)
EVAL="$HERE/gltf_eval.py"
T=$(mktemp -d "${TMPDIR:-/tmp}/rtpack-gltfeval.XXXXXX")
trap 'rm -rf "$T"' EXIT
pass=0 fail=0
: "$RTPLAY"
ok() { pass=$((pass+1)); }
bad() { fail=$((fail+1)); echo "FAIL: $*"; }

# ---- test assets written here (spec-level glTF, no rtpack code involved) ----
if python3 - "$T" <<'PY'
import base64, json, math, struct, sys, os
out = sys.argv[1]

class Asset:
    def __init__(self):
        self.bin = bytearray()
        self.doc = {'asset': {'version': '2.0', 'generator': 'cli_gltf_eval.sh'},
                    'buffers': [], 'bufferViews': [], 'accessors': []}
    def view(self, data, stride=None):
        while len(self.bin) % 4: self.bin.append(0)
        v = {'buffer': 0, 'byteOffset': len(self.bin), 'byteLength': len(data)}
        if stride: v['byteStride'] = stride
        self.bin += data
        self.doc['bufferViews'].append(v)
        return len(self.doc['bufferViews']) - 1
    def acc(self, view, ct, typ, count, offset=0, normalized=False, minmax=None, sparse=None):
        a = {'componentType': ct, 'type': typ, 'count': count}
        if view is not None: a['bufferView'] = view
        if offset: a['byteOffset'] = offset
        if normalized: a['normalized'] = True
        if minmax: a['min'], a['max'] = minmax
        if sparse: a['sparse'] = sparse
        self.doc['accessors'].append(a)
        return len(self.doc['accessors']) - 1
    def data(self, fmt, rows, ct, typ, normalized=False, minmax=False):
        v = self.view(b''.join(struct.pack('<' + fmt, *r) for r in rows))
        mm = None
        if minmax:
            mm = ([min(r[i] for r in rows) for i in range(len(rows[0]))],
                  [max(r[i] for r in rows) for i in range(len(rows[0]))])
        return self.acc(v, ct, typ, len(rows), normalized=normalized, minmax=mm)
    def save(self, path, external=None):
        doc = self.doc
        while len(self.bin) % 4: self.bin.append(0)
        if path.endswith('.glb'):
            doc['buffers'] = [{'byteLength': len(self.bin)}]
            js = json.dumps(doc).encode()
            js += b' ' * (-len(js) % 4)
            body = struct.pack('<II', len(js), 0x4E4F534A) + js + struct.pack('<II', len(self.bin), 0x004E4942) + bytes(self.bin)
            data = struct.pack('<III', 0x46546C67, 2, 12 + len(body)) + body
            open(path, 'wb').write(data)
            return
        if external:
            uri_name, file_name = external
            open(os.path.join(os.path.dirname(path), file_name), 'wb').write(self.bin)
            doc['buffers'] = [{'byteLength': len(self.bin), 'uri': uri_name}]
        else:
            doc['buffers'] = [{'byteLength': len(self.bin),
                               'uri': 'data:application/octet-stream;base64,' + base64.b64encode(bytes(self.bin)).decode()}]
        open(path, 'w').write(json.dumps(doc, indent=1))

def axis_angle(ax, deg):
    n = math.sqrt(sum(c * c for c in ax)); h = math.radians(deg) / 2
    return tuple(c / n * math.sin(h) for c in ax) + (math.cos(h),)

def col_major_translate(x, y, z):
    return (1, 0, 0, 0, 0, 1, 0, 0, 0, 0, 1, 0, x, y, z, 1)

SEG, RINGS = 12, 6
def cylinder():
    pos, tri, rc = [], [], []
    for r in range(RINGS + 1):
        for s in range(SEG):
            a = 2 * math.pi * s / SEG
            pos.append((0.5 * math.cos(a), 2.0 * r / RINGS, -0.5 * math.sin(a)))
            rc.append((r, s))
    for r in range(RINGS):
        for s in range(SEG):
            a = r * SEG + s; b = r * SEG + (s + 1) % SEG
            tri += [(a, b, b + SEG), (a, b + SEG, a + SEG)]
    return pos, tri, rc

def two_joint_weights(pos, rc, scale_odd):
    w = []
    for (x, y, z), (r, s) in zip(pos, rc):
        h = y / 2
        k = scale_odd if r % 2 else 1.0
        w.append(((1 - h) * k, h * k, 0.0, 0.0))   # odd rows deliberately not summing to 1
    return w

def ground(A):
    p = A.data('fff', [(-2, -1, -2), (2, -1, -2), (2, -1, 2), (-2, -1, 2)], 5126, 'VEC3', minmax=True)
    i = A.data('H', [(0,), (2,), (1,), (0,), (3,), (2,)], 5123, 'SCALAR')
    return {'name': 'ground', 'primitives': [{'attributes': {'POSITION': p}, 'indices': i}]}

def anim(A, name, channels):
    """channels: (node, path, interp, times, values as tuples, fmt, ct, typ, normalized)"""
    a = {'name': name, 'channels': [], 'samplers': []}
    for node, path, interp, times, values, fmt, ct, typ, norm in channels:
        ti = A.data('f', [(t,) for t in times], 5126, 'SCALAR', minmax=True)
        vo = A.data(fmt, values, ct, typ, normalized=norm)
        a['samplers'].append({'input': ti, 'output': vo, 'interpolation': interp})
        a['channels'].append({'sampler': len(a['samplers']) - 1, 'target': {'node': node, 'path': path}})
    return a

pos, tri, rc = cylinder()

# --- A: cyl_basic.gltf - float weights, ushort joints, LINEAR with a slerp
#     beyond 180 degrees (shortest path), key times starting at 0.25 s,
#     mirrored (negative determinant) static ground quad.
A = Asset()
P = A.data('fff', pos, 5126, 'VEC3', minmax=True)
I = A.data('H', [(i,) for t in tri for i in t], 5123, 'SCALAR')
J = A.data('HHHH', [(0, 1, 0, 0)] * len(pos), 5123, 'VEC4')
W = A.data('ffff', two_joint_weights(pos, rc, 2.0), 5126, 'VEC4')
IBM = A.data('f' * 16, [col_major_translate(0, 0, 0), col_major_translate(0, -1, 0)], 5126, 'MAT4')
A.doc['meshes'] = [{'name': 'cylinder', 'primitives': [{'attributes': {'POSITION': P, 'JOINTS_0': J, 'WEIGHTS_0': W}, 'indices': I}]}, ground(A)]
A.doc['nodes'] = [
    {'name': 'root', 'children': [1]},
    {'name': 'bone', 'translation': [0, 1, 0]},
    {'name': 'skinned', 'mesh': 0, 'skin': 0, 'translation': [5, 0, 0]},
    {'name': 'ground', 'mesh': 1, 'matrix': [-1, 0, 0, 0, 0, 1, 0, 0, 0, 0, 1, 0, 0, -3, 0, 1]},
]
A.doc['skins'] = [{'joints': [0, 1], 'inverseBindMatrices': IBM}]
A.doc['scenes'] = [{'nodes': [0, 2, 3]}]
A.doc['scene'] = 0
A.doc['animations'] = [anim(A, 'bend', [
    (0, 'translation', 'LINEAR', [0.25, 0.75, 1.5], [(0, 0, 0), (0.5, 0, 0), (1, 0.2, 0)], 'fff', 5126, 'VEC3', False),
    (1, 'rotation', 'LINEAR', [0.25, 0.75, 1.5], [(0, 0, 0, 1), axis_angle((0, 0, 1), 90), axis_angle((1, 0, 0), 200)], 'ffff', 5126, 'VEC4', False),
])]
A.save(os.path.join(out, 'cyl_basic.gltf'))
# Same asset, external buffer whose URI is percent-encoded.
A.save(os.path.join(out, 'cyl_uri.gltf'), external=('cyl%20uri.bin', 'cyl uri.bin'))

# --- B: cyl_packed.glb - one interleaved bufferView (byteStride 20):
#     POSITION float, JOINTS_0 ubyte, WEIGHTS_0 normalized ubyte; ubyte indices;
#     animation 0: CUBICSPLINE rotation, STEP translation, LINEAR scale;
#     animation 1: LINEAR rotation as normalized SHORT, times from 1.0 s.
B = Asset()
inter = bytearray()
for p, w in zip(pos, two_joint_weights(pos, rc, 0.5)):
    inter += struct.pack('<fffBBBBBBBB', *p, 0, 1, 0, 0, round(255 * w[0]), round(255 * w[1]), 0, 0)
V = B.view(bytes(inter), stride=20)
P = B.acc(V, 5126, 'VEC3', len(pos), 0, minmax=([min(p[i] for p in pos) for i in range(3)], [max(p[i] for p in pos) for i in range(3)]))
J = B.acc(V, 5121, 'VEC4', len(pos), 12)
W = B.acc(V, 5121, 'VEC4', len(pos), 16, normalized=True)
I = B.data('B', [(i,) for t in tri for i in t], 5121, 'SCALAR')
IBM = B.data('f' * 16, [col_major_translate(0, 0, 0), col_major_translate(0, -1, 0)], 5126, 'MAT4')
B.doc['meshes'] = [{'name': 'cylinder', 'primitives': [{'attributes': {'POSITION': P, 'JOINTS_0': J, 'WEIGHTS_0': W}, 'indices': I, 'mode': 4}]}]
B.doc['nodes'] = [
    {'name': 'root', 'children': [1], 'scale': [1, 1, 1]},
    {'name': 'bone', 'translation': [0, 1, 0]},
    {'name': 'skinned', 'mesh': 0, 'skin': 0},
]
B.doc['skins'] = [{'joints': [0, 1], 'inverseBindMatrices': IBM, 'skeleton': 0}]
B.doc['scenes'] = [{'nodes': [0, 2]}]
q = [(0, 0, 0, 1), axis_angle((0, 0, 1), 80), axis_angle((1, 1, 0), 120)]
cub = []
for k in range(3):
    cub += [(0, 0, 0.1 * (k + 1), 0), q[k], (0.2, 0, 0, -0.1 * k)]
def short(qq): return tuple(int(round(c * 32767)) for c in qq)
B.doc['animations'] = [
    anim(B, 'cubic', [
        (1, 'rotation', 'CUBICSPLINE', [0, 0.6, 1.2], cub, 'ffff', 5126, 'VEC4', False),
        (0, 'translation', 'STEP', [0, 0.4, 0.9], [(0, 0, 0), (0.3, 0, 0.1), (0.6, -0.2, 0)], 'fff', 5126, 'VEC3', False),
        (0, 'scale', 'LINEAR', [0, 1.2], [(1, 1, 1), (1.5, 0.8, 1.2)], 'fff', 5126, 'VEC3', False),
    ]),
    anim(B, 'short', [
        (1, 'rotation', 'LINEAR', [1.0, 2.0], [short(axis_angle((0, 0, 1), -30)), short(axis_angle((0, 1, 1), 100))], 'hhhh', 5122, 'VEC4', True),
    ]),
]
B.save(os.path.join(out, 'cyl_packed.glb'))

# --- C: cyl_sets.gltf - three joints spread over JOINTS_0/WEIGHTS_0 and
#     JOINTS_1/WEIGHTS_1; external buffer.
C = Asset()
P = C.data('fff', pos, 5126, 'VEC3', minmax=True)
I = C.data('I', [(i,) for t in tri for i in t], 5125, 'SCALAR')
w3 = [(max(0.0, 1 - y), max(0.0, 1 - abs(y - 1)), max(0.0, y - 1)) for (x, y, z) in pos]
J0 = C.data('HHHH', [(0, 1, 0, 0)] * len(pos), 5123, 'VEC4')
W0 = C.data('ffff', [(a, b, 0.0, 0.0) for a, b, c in w3], 5126, 'VEC4')
J1 = C.data('HHHH', [(2, 0, 0, 0)] * len(pos), 5123, 'VEC4')
W1 = C.data('ffff', [(c, 0.0, 0.0, 0.0) for a, b, c in w3], 5126, 'VEC4')
IBM = C.data('f' * 16, [col_major_translate(0, 0, 0), col_major_translate(0, -1, 0), col_major_translate(0, -1.5, 0)], 5126, 'MAT4')
C.doc['meshes'] = [{'name': 'cylinder', 'primitives': [{'attributes': {'POSITION': P, 'JOINTS_0': J0, 'WEIGHTS_0': W0, 'JOINTS_1': J1, 'WEIGHTS_1': W1}, 'indices': I}]}]
C.doc['nodes'] = [
    {'name': 'root', 'children': [1]},
    {'name': 'bone', 'translation': [0, 1, 0], 'children': [3]},
    {'name': 'skinned', 'mesh': 0, 'skin': 0},
    {'name': 'tip', 'translation': [0, 0.5, 0]},
]
C.doc['skins'] = [{'joints': [0, 1, 3], 'inverseBindMatrices': IBM}]
C.doc['scenes'] = [{'nodes': [0, 2]}]
C.doc['animations'] = [anim(C, 'wave', [
    (1, 'rotation', 'LINEAR', [0, 1], [(0, 0, 0, 1), axis_angle((0, 0, 1), 45)], 'ffff', 5126, 'VEC4', False),
    (3, 'rotation', 'LINEAR', [0, 1], [(0, 0, 0, 1), axis_angle((1, 0, 0), 90)], 'ffff', 5126, 'VEC4', False),
])]
C.save(os.path.join(out, 'cyl_sets.gltf'), external=('cyl_sets.bin', 'cyl_sets.bin'))

# --- D: cyl_morph.gltf - skin + two morph targets (one sparse, no bufferView),
#     animated weights on the skinned node; a second, unskinned instance of the
#     same mesh ("rest") uses the mesh's default weights and its own transform;
#     animation 1 animates the weights as normalized UNSIGNED_BYTE.
D = Asset()
P = D.data('fff', pos, 5126, 'VEC3', minmax=True)
I = D.data('H', [(i,) for t in tri for i in t], 5123, 'SCALAR')
J = D.data('HHHH', [(0, 1, 0, 0)] * len(pos), 5123, 'VEC4')
W = D.data('ffff', two_joint_weights(pos, rc, 1.0), 5126, 'VEC4')
IBM = D.data('f' * 16, [col_major_translate(0, 0, 0), col_major_translate(0, -1, 0)], 5126, 'MAT4')
top = [k for k, (r, s) in enumerate(rc) if r == RINGS]
si = D.view(b''.join(struct.pack('<H', k) for k in top))
sv = D.view(b''.join(struct.pack('<fff', 0.6 * pos[k][0], 0.0, 0.6 * pos[k][2]) for k in top))
T0 = D.acc(None, 5126, 'VEC3', len(pos), minmax=([-0.3, 0, -0.3], [0.3, 0, 0.3]),
           sparse={'count': len(top), 'indices': {'bufferView': si, 'componentType': 5123}, 'values': {'bufferView': sv}})
T1 = D.data('fff', [(0.0, 0.2 if r == 3 else 0.0, 0.0) for (r, s) in rc], 5126, 'VEC3', minmax=True)
D.doc['meshes'] = [{'name': 'cylinder', 'weights': [0.5, 0.0],
                    'primitives': [{'attributes': {'POSITION': P, 'JOINTS_0': J, 'WEIGHTS_0': W}, 'indices': I,
                                    'targets': [{'POSITION': T0}, {'POSITION': T1}]}]}]
D.doc['nodes'] = [
    {'name': 'root', 'children': [1]},
    {'name': 'bone', 'translation': [0, 1, 0]},
    {'name': 'skinned', 'mesh': 0, 'skin': 0},
    {'name': 'rest', 'mesh': 0, 'translation': [3, 0, 0], 'rotation': list(axis_angle((0, 1, 0), 30))},
]
D.doc['skins'] = [{'joints': [0, 1], 'inverseBindMatrices': IBM}]
D.doc['scenes'] = [{'nodes': [0, 2, 3]}]
D.doc['animations'] = [anim(D, 'pulse', [
    (2, 'weights', 'LINEAR', [0, 1, 2], [(0.0,), (0.0,), (1.0,), (0.5,), (0.25,), (1.0,)], 'f', 5126, 'SCALAR', False),
    (1, 'rotation', 'LINEAR', [0, 2], [(0, 0, 0, 1), axis_angle((1, 0, 1), 70)], 'ffff', 5126, 'VEC4', False),
]), anim(D, 'quantized', [  # animation 1: weights as normalized UNSIGNED_BYTE
    (2, 'weights', 'LINEAR', [0.5, 1.5], [(255,), (0,), (51,), (204,)], 'B', 5121, 'SCALAR', True),
])]
D.save(os.path.join(out, 'cyl_morph.gltf'))

# --- E: cyl_instances.gltf - instance order and node animation: the scene
#     lists its roots as [5, 2, 0] so depth-first order (5, 1, 3) differs from
#     node index order; one quad mesh instanced twice, once under an animated
#     (LINEAR rotation, CUBICSPLINE scale) parent, once with a negative
#     determinant; the skinned cylinder's joints live in another subtree.
E = Asset()
P = E.data('fff', pos, 5126, 'VEC3', minmax=True)
I = E.data('H', [(i,) for t in tri for i in t], 5123, 'SCALAR')
J = E.data('HHHH', [(0, 1, 0, 0)] * len(pos), 5123, 'VEC4')
W = E.data('ffff', two_joint_weights(pos, rc, 1.0), 5126, 'VEC4')
IBM = E.data('f' * 16, [col_major_translate(0, 0, 0), col_major_translate(0, -1, 0)], 5126, 'MAT4')
E.doc['meshes'] = [{'name': 'cylinder', 'primitives': [{'attributes': {'POSITION': P, 'JOINTS_0': J, 'WEIGHTS_0': W}, 'indices': I}]}, ground(E)]
E.doc['nodes'] = [
    {'name': 'holder', 'children': [1, 3], 'translation': [0, 0.5, 0]},
    {'name': 'skinned', 'mesh': 0, 'skin': 0},
    {'name': 'root', 'children': [4], 'translation': [0, 0, 1]},
    {'name': 'twin', 'mesh': 1, 'translation': [0, 2, 0]},
    {'name': 'bone', 'translation': [0, 1, 0]},
    {'name': 'mirror', 'mesh': 1, 'scale': [1, -1, 1], 'translation': [0, -2, 0]},
]
E.doc['skins'] = [{'joints': [2, 4], 'inverseBindMatrices': IBM}]
E.doc['scenes'] = [{'nodes': [5, 2, 0]}]
E.doc['animations'] = [anim(E, 'turn', [
    (0, 'rotation', 'LINEAR', [0, 1], [(0, 0, 0, 1), axis_angle((0, 1, 0), 120)], 'ffff', 5126, 'VEC4', False),
    (0, 'scale', 'CUBICSPLINE', [0, 1], [(0, 0, 0), (1, 1, 1), (1, 0, 0), (0, 1, 0), (2, 1, 0.5), (0, 0, 0)], 'fff', 5126, 'VEC3', False),
    (4, 'rotation', 'STEP', [0, 0.5], [(0, 0, 0, 1), axis_angle((1, 0, 0), 60)], 'ffff', 5126, 'VEC4', False),
])]
E.save(os.path.join(out, 'cyl_instances.gltf'))
PY
then ok; else bad "writing the test assets"; fi

# frames_of FILE [opts]: frame count from `rtpack compile --json` (lossless; kept as $T/c.rtpack)
frames_of() {
  local f=$1; shift
  "$RTPACK" compile "$f" -o "$T/c.rtpack" --tolerance 0 --json "$@" >"$T/cjson" 2>"$T/err" || { echo 0; return; }
  python3 -c 'import json,sys; print(json.load(open(sys.argv[1]))["frames"])' "$T/cjson"
}

# check_file LABEL FILE ANIM(-|index) FRAMES...
check_file() {
  local label=$1 f=$2 an=$3; shift 3
  local ropt=() eopt=()
  if [ "$an" != - ]; then ropt=(--animation "$an"); eopt=(--animation "$an"); fi
  local nf
  nf=$(frames_of "$f" "${ropt[@]}")
  if [ "$nf" = 0 ]; then bad "$label: rtpack compile failed: $(head -1 "$T/err")"; return; fi
  local frames="$* $((nf - 1))" n
  for n in $frames; do
    [ "$n" -lt "$nf" ] || continue
    if ! "$RTPACK" extract "$f" --frame "$n" -o "$T/a.obj" "${ropt[@]}" >/dev/null 2>"$T/err"; then
      bad "$label frame $n: rtpack extract failed: $(head -1 "$T/err")"; continue
    fi
    python3 "$EVAL" "$f" --frame "$n" --check "$T/a.obj" --rel 1e-4 "${eopt[@]}" >"$T/cmp" 2>"$T/err"
    case $? in
      0) ok ;;
      1) bad "$label frame $n: extract differs from the independent evaluation"; sed 's/^/  | /' "$T/cmp" | head -8 ;;
      *) bad "$label frame $n: gltf_eval.py failed: $(head -1 "$T/err")"; continue ;;
    esac
    echo "  $label frame $n/$nf: $(tail -1 "$T/cmp")"
  done
  # The lossless .rtpack decodes to the same frame (triangles come back in hierarchy order).
  n=$((nf / 2))
  if "$RTPACK" extract "$T/c.rtpack" --frame "$n" -o "$T/c.obj" >/dev/null 2>"$T/err"; then
    if python3 "$EVAL" "$f" --frame "$n" --check "$T/c.obj" --rel 1e-4 "${eopt[@]}" >"$T/cmp" 2>"$T/err"; then ok; else
      bad "$label frame $n of the lossless .rtpack differs"; sed 's/^/  | /' "$T/cmp" "$T/err" | head -8
    fi
    echo "  $label .rtpack frame $n/$nf: $(tail -1 "$T/cmp")"
  else
    bad "$label: extract from the compiled file: $(head -1 "$T/err")"
  fi
}

check_file "cyl_basic.gltf" "$T/cyl_basic.gltf" - 0 8 15 29
check_file "cyl_uri.gltf" "$T/cyl_uri.gltf" - 20
check_file "cyl_packed.glb" "$T/cyl_packed.glb" - 0 5 12 18 27
check_file "cyl_packed.glb anim 1" "$T/cyl_packed.glb" 1 0 11 23
check_file "cyl_sets.gltf" "$T/cyl_sets.gltf" - 0 10 21
check_file "cyl_morph.gltf" "$T/cyl_morph.gltf" - 0 15 30 44
check_file "cyl_morph.gltf anim 1" "$T/cyl_morph.gltf" 1 0 17
check_file "cyl_instances.gltf" "$T/cyl_instances.gltf" - 0 9 16 22

# --time T and --frame N agree (t = t0 + N/30; cyl_basic starts at 0.25 s).
if python3 "$EVAL" "$T/cyl_basic.gltf" --frame 9 -o "$T/f.obj" && python3 "$EVAL" "$T/cyl_basic.gltf" --time 0.55 -o "$T/t.obj" &&
   [ "$(tail -n +2 "$T/f.obj")" = "$(tail -n +2 "$T/t.obj")" ]; then ok; else bad "gltf_eval.py --time 0.55 differs from --frame 9"; fi

if [ -n "$SHARED" ] && [ -d "$SHARED" ]; then
  for rel in skinned/CesiumMan/glTF/CesiumMan.gltf skinned/simple_skin/simple_skin.gltf; do
    if [ -f "$SHARED/$rel" ]; then check_file "$rel" "$SHARED/$rel" - 0 7 23 40 101
    else bad "$SHARED/$rel is missing"; fi
  done
  rel=skinned/CesiumMan/glTF_Binary/CesiumMan.glb
  if [ -f "$SHARED/$rel" ]; then check_file "$rel" "$SHARED/$rel" - 13; else bad "$SHARED/$rel is missing"; fi
  # Not skinned, same evaluation path: morph weights, node TRS animation,
  # instance order (BoxAnimated's scene lists node 3 before node 0's subtree),
  # and InterpolationTest's CUBICSPLINE / STEP animations picked by index.
  check_shared() {
    local rel=$1; shift
    local label=$rel
    [ "$1" != - ] && label="$rel anim $1"
    if [ -f "$SHARED/$rel" ]; then check_file "$label" "$SHARED/$rel" "$@"; else bad "$SHARED/$rel is missing"; fi
  }
  check_shared morph/AnimatedMorphCube/glTF/AnimatedMorphCube.gltf - 17 50
  check_shared morph/SimpleMorph/glTF/SimpleMorph.gltf - 13 44
  check_shared rigid/BoxAnimated/BoxAnimated.gltf - 21 57
  check_shared hard/tinygltf/unassigned-skeleton.gltf - 33 99
  for an in 2 3 4 7; do check_shared rigid/InterpolationTest/glTF/InterpolationTest.gltf "$an" 11 23; done
else
  echo "skipped: shared data (${SHARED:-unset}) absent: CesiumMan and simple_skin not checked"
fi

echo "$pass passed, $fail failed"
[ "$fail" = 0 ]
