#!/usr/bin/env python3
"""gltf_eval.py - an independent glTF 2.0 evaluator (Python 3 standard library only).

Written from the glTF 2.0 specification (sections 3.5 Nodes and hierarchy,
3.6 Accessors, 3.7 Geometry incl. skins and morph targets, 3.11 Animations,
Appendix C interpolation), not from rtpack's importer: it is the reference
that `rtpack extract` is checked against (tests/cli_gltf_eval.sh).

    gltf_eval.py FILE.gltf|FILE.glb --time T [-o out.obj] [--animation INDEX] [--scene N]
    gltf_eval.py FILE --frame N [--fps 30] ...   time = t0 + N / fps, t0 = the
                                                 animation's first key time
    gltf_eval.py FILE --info                     animations and their time ranges
    gltf_eval.py --compare REF.obj TEST.obj [--rel 1e-4]
                                                 max difference, exit 1 when it
                                                 exceeds rel x REF's bbox diagonal
    gltf_eval.py FILE --frame N --check TEST.obj [--rel 1e-4]
                                                 evaluate and compare in one go

Evaluates: buffers (GLB BIN chunk, data: URIs, external files), accessors (all
component types, normalized, byteStride, matrix column padding, sparse,
accessors without bufferView), the node hierarchy (matrix or TRS), the chosen
animation (LINEAR with quaternion slerp, STEP, CUBICSPLINE; translation,
rotation, scale, weights), morph targets (POSITION), skinning (every
JOINTS_n/WEIGHTS_n set, inverseBindMatrices, weights renormalised to sum 1,
the skinned node's own transform ignored as the spec demands).

Output: an OBJ with one `o node<N>/<mesh name>` per mesh instance (every
node with a mesh reachable from the scene), in node index order (the order
rtpack uses; glTF defines none); primitives of a mesh
concatenated in order; each primitive's vertices in accessor order (all of
them, referenced or not); triangles of modes TRIANGLES, TRIANGLE_STRIP and
TRIANGLE_FAN (points and lines are skipped, and an instance left without
triangles is not written); winding reversed for instances whose world matrix
has a negative determinant (non-skinned only).
"""
import argparse
import base64
import bisect
import json
import math
import os
import struct
import sys
import urllib.parse


class GltfError(Exception):
    pass


# ---- 4x4 matrices: row-major, flat lists of 16 floats ---------------------

IDENTITY = [1.0, 0.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 0.0, 1.0]


def mat_mul(a, b):
    r = [0.0] * 16
    for i in range(4):
        ai = a[4 * i:4 * i + 4]
        for j in range(4):
            r[4 * i + j] = ai[0] * b[j] + ai[1] * b[4 + j] + ai[2] * b[8 + j] + ai[3] * b[12 + j]
    return r


def mat_from_column_major(m):
    return [m[4 * c + r] for r in range(4) for c in range(4)]


def mat_det3(m):
    return (m[0] * (m[5] * m[10] - m[6] * m[9]) - m[1] * (m[4] * m[10] - m[6] * m[8])
            + m[2] * (m[4] * m[9] - m[5] * m[8]))


def quat_normalize(q):
    n = math.sqrt(sum(c * c for c in q))
    if n == 0.0:
        return (0.0, 0.0, 0.0, 1.0)
    return tuple(c / n for c in q)


def mat_trs(t, r, s):
    x, y, z, w = quat_normalize(r)
    # Rotation matrix of the unit quaternion (x, y, z, w), then columns scaled.
    r00 = 1 - 2 * (y * y + z * z)
    r01 = 2 * (x * y - z * w)
    r02 = 2 * (x * z + y * w)
    r10 = 2 * (x * y + z * w)
    r11 = 1 - 2 * (x * x + z * z)
    r12 = 2 * (y * z - x * w)
    r20 = 2 * (x * z - y * w)
    r21 = 2 * (y * z + x * w)
    r22 = 1 - 2 * (x * x + y * y)
    return [r00 * s[0], r01 * s[1], r02 * s[2], t[0],
            r10 * s[0], r11 * s[1], r12 * s[2], t[1],
            r20 * s[0], r21 * s[1], r22 * s[2], t[2],
            0.0, 0.0, 0.0, 1.0]


def xform(m, p):
    x, y, z = p
    return (m[0] * x + m[1] * y + m[2] * z + m[3],
            m[4] * x + m[5] * y + m[6] * z + m[7],
            m[8] * x + m[9] * y + m[10] * z + m[11])


# ---- file and buffers -------------------------------------------------------

GLB_MAGIC = 0x46546C67
CHUNK_JSON = 0x4E4F534A
CHUNK_BIN = 0x004E4942


def load_gltf(path):
    with open(path, 'rb') as f:
        data = f.read()
    bin_chunk = None
    if len(data) >= 4 and struct.unpack_from('<I', data, 0)[0] == GLB_MAGIC:
        if len(data) < 12:
            raise GltfError('%s: GLB header truncated' % path)
        _, version, length = struct.unpack_from('<III', data, 0)
        if version != 2:
            raise GltfError('%s: GLB version %d' % (path, version))
        if length > len(data):
            raise GltfError('%s: GLB length %d > file size %d' % (path, length, len(data)))
        pos, js = 12, None
        while pos < length:
            if length - pos < 8:
                raise GltfError('%s: chunk header truncated at byte %d' % (path, pos))
            clen, ctype = struct.unpack_from('<II', data, pos)
            if clen > length - pos - 8:
                raise GltfError('%s: chunk at byte %d overruns the file' % (path, pos))
            body = data[pos + 8:pos + 8 + clen]
            if js is None:
                if ctype != CHUNK_JSON:
                    raise GltfError('%s: first chunk is not JSON' % path)
                js = body
            elif ctype == CHUNK_BIN and bin_chunk is None:
                bin_chunk = body
            pos += 8 + clen
        if js is None:
            raise GltfError('%s: no JSON chunk' % path)
        doc = json.loads(js.decode('utf-8'))
    else:
        text = data.decode('utf-8')
        if text.startswith('\ufeff'):
            text = text[1:]
        doc = json.loads(text)
    if not str(doc.get('asset', {}).get('version', '')).startswith('2'):
        raise GltfError('%s: not glTF 2.x' % path)
    base_dir = os.path.dirname(os.path.abspath(path))
    buffers = []
    for i, b in enumerate(doc.get('buffers', [])):
        uri = b.get('uri')
        if uri is None:
            if i != 0 or bin_chunk is None:
                raise GltfError('%s: buffer %d has no uri and no GLB BIN chunk' % (path, i))
            raw = bin_chunk
        elif uri.startswith('data:'):
            head, _, payload = uri.partition(',')
            if not head.endswith(';base64'):
                raise GltfError('%s: buffer %d: data URI is not base64' % (path, i))
            raw = base64.b64decode(payload)
        else:
            with open(os.path.join(base_dir, urllib.parse.unquote(uri)), 'rb') as f:
                raw = f.read()
        if len(raw) < b.get('byteLength', 0):
            raise GltfError('%s: buffer %d: %d bytes < byteLength %d' % (path, i, len(raw), b['byteLength']))
        buffers.append(raw)
    return doc, buffers


# ---- accessors --------------------------------------------------------------

COMPONENT = {5120: ('b', 1), 5121: ('B', 1), 5122: ('h', 2), 5123: ('H', 2), 5125: ('I', 4), 5126: ('f', 4)}
NCOMP = {'SCALAR': 1, 'VEC2': 2, 'VEC3': 3, 'VEC4': 4, 'MAT2': 4, 'MAT3': 9, 'MAT4': 16}
MATRIX_ROWS = {'MAT2': 2, 'MAT3': 3, 'MAT4': 4}


def normalize_int(v, ct):
    # Spec 3.11 / 3.6.2.3: signed values map with max(c / MAX, -1).
    if ct == 5120:
        return max(v / 127.0, -1.0)
    if ct == 5121:
        return v / 255.0
    if ct == 5122:
        return max(v / 32767.0, -1.0)
    if ct == 5123:
        return v / 65535.0
    if ct == 5125:
        return v / 4294967295.0
    return v


class Gltf:
    def __init__(self, path):
        self.path = path
        self.doc, self.buffers = load_gltf(path)
        self._acc_cache = {}

    def accessor(self, index):
        """List of tuples (ints for unnormalized integer types, else floats)."""
        if index in self._acc_cache:
            return self._acc_cache[index]
        doc = self.doc
        accs = doc.get('accessors', [])
        if not (0 <= index < len(accs)):
            raise GltfError('%s: accessor %d does not exist' % (self.path, index))
        acc = accs[index]
        ct = acc['componentType']
        if ct not in COMPONENT:
            raise GltfError('%s: accessor %d: componentType %d' % (self.path, index, ct))
        fmt, csize = COMPONENT[ct]
        ncomp = NCOMP[acc['type']]
        count = acc['count']
        rows = MATRIX_ROWS.get(acc['type'], ncomp)
        cols = ncomp // rows
        col_stride = (rows * csize + 3) & ~3 if cols > 1 else rows * csize  # columns start 4-aligned
        elem_size = cols * col_stride
        if 'bufferView' in acc:
            view = doc['bufferViews'][acc['bufferView']]
            buf = self.buffers[view['buffer']]
            vstart = view.get('byteOffset', 0)
            vlen = view['byteLength']
            if vstart + vlen > len(buf):
                raise GltfError('%s: bufferView %d overruns buffer' % (self.path, acc['bufferView']))
            stride = view.get('byteStride') or elem_size
            start = vstart + acc.get('byteOffset', 0)
            if count > 0 and acc.get('byteOffset', 0) + (count - 1) * stride + elem_size > vlen:
                raise GltfError('%s: accessor %d overruns bufferView %d' % (self.path, index, acc['bufferView']))
            colfmt = '<' + fmt * rows
            if cols == 1 and stride == elem_size:
                out = list(struct.iter_unpack(colfmt, buf[start:start + count * elem_size]))
            else:
                out = []
                for i in range(count):
                    off = start + i * stride
                    e = ()
                    for c in range(cols):
                        e += struct.unpack_from(colfmt, buf, off + c * col_stride)
                    out.append(e)
        else:
            zero = 0.0 if ct == 5126 else 0
            out = [(zero,) * ncomp] * count
        sparse = acc.get('sparse')
        if sparse:
            out = list(out)
            n = sparse['count']
            ind, val = sparse['indices'], sparse['values']
            ifmt, isize = COMPONENT[ind['componentType']]
            iview = doc['bufferViews'][ind['bufferView']]
            ibuf = self.buffers[iview['buffer']]
            ioff = iview.get('byteOffset', 0) + ind.get('byteOffset', 0)
            vview = doc['bufferViews'][val['bufferView']]
            vbuf = self.buffers[vview['buffer']]
            voff = vview.get('byteOffset', 0) + val.get('byteOffset', 0)
            if ioff + n * isize > len(ibuf) or voff + n * elem_size > len(vbuf):
                raise GltfError('%s: accessor %d: sparse data overruns its buffer' % (self.path, index))
            for k in range(n):
                i = struct.unpack_from('<' + ifmt, ibuf, ioff + k * isize)[0]
                if i >= count:
                    raise GltfError('%s: accessor %d: sparse index %d >= count %d' % (self.path, index, i, count))
                e = ()
                for c in range(cols):
                    e += struct.unpack_from('<' + fmt * rows, vbuf, voff + k * elem_size + c * col_stride)
                out[i] = e
        if acc.get('normalized') and ct != 5126:
            out = [tuple(normalize_int(v, ct) for v in e) for e in out]
        self._acc_cache[index] = out
        return out

    def floats(self, index):
        """Accessor as float tuples; integer components of animation outputs
        and weights are normalized per spec even when the flag is missing."""
        acc = self.doc['accessors'][index]
        data = self.accessor(index)
        ct = acc['componentType']
        if ct != 5126 and not acc.get('normalized'):
            return [tuple(float(v) for v in e) for e in data]
        return data


# ---- animation sampling ------------------------------------------------------

def slerp(a, b, u):
    # Spec Appendix C: shortest path spherical linear interpolation.
    d = sum(x * y for x, y in zip(a, b))
    s = 1.0
    if d < 0.0:
        d, s = -d, -1.0
    if d > 1.0 - 1e-9:
        r = tuple((1 - u) * x + u * s * y for x, y in zip(a, b))
        return quat_normalize(r)
    ang = math.acos(min(1.0, d))
    sa = math.sin(ang)
    wa = math.sin(ang * (1 - u)) / sa
    wb = s * math.sin(ang * u) / sa
    return tuple(wa * x + wb * y for x, y in zip(a, b))


def sample(times, values, interp, t, is_rotation):
    """values: one tuple per key (CUBICSPLINE: in-tangent, value, out-tangent per key)."""
    n = len(times)
    cubic = interp == 'CUBICSPLINE'

    def val(k):
        return values[3 * k + 1] if cubic else values[k]

    if n == 0:
        return None
    if t <= times[0] or n == 1:
        return val(0)
    if t >= times[-1]:
        return val(n - 1)
    k = bisect.bisect_right(times, t) - 1
    t0, t1 = times[k], times[k + 1]
    td = t1 - t0
    u = (t - t0) / td if td > 0 else 0.0
    if interp == 'STEP':
        return val(k)
    if cubic:
        vk, bk = values[3 * k + 1], values[3 * k + 2]
        ak1, vk1 = values[3 * (k + 1)], values[3 * (k + 1) + 1]
        u2, u3 = u * u, u * u * u
        h00 = 2 * u3 - 3 * u2 + 1
        h10 = u3 - 2 * u2 + u
        h01 = -2 * u3 + 3 * u2
        h11 = u3 - u2
        r = tuple(h00 * p0 + h10 * td * m0 + h01 * p1 + h11 * td * m1
                  for p0, m0, p1, m1 in zip(vk, bk, vk1, ak1))
        return quat_normalize(r) if is_rotation else r
    # LINEAR
    if is_rotation:
        return slerp(quat_normalize(val(k)), quat_normalize(val(k + 1)), u)
    return tuple((1 - u) * x + u * y for x, y in zip(val(k), val(k + 1)))


class Evaluator:
    def __init__(self, g, animation=None, scene=None):
        self.g = g
        doc = g.doc
        self.nodes = doc.get('nodes', [])
        anims = doc.get('animations', [])
        if animation is None:
            self.anim = anims[0] if anims else None
        else:
            if not (0 <= animation < len(anims)):
                raise GltfError('%s: animation %d does not exist' % (g.path, animation))
            self.anim = anims[animation]
        scenes = doc.get('scenes', [])
        if scene is None:
            scene = doc.get('scene', 0)
        if scenes:
            if not (0 <= scene < len(scenes)):
                raise GltfError('%s: scene %d does not exist' % (g.path, scene))
            self.roots = scenes[scene].get('nodes', [])
        else:
            # No scenes: every node without a parent.
            children = {c for n in self.nodes for c in n.get('children', [])}
            self.roots = [i for i in range(len(self.nodes)) if i not in children]
        self.parent = {}
        for i, n in enumerate(self.nodes):
            for c in n.get('children', []):
                if c in self.parent or not (0 <= c < len(self.nodes)):
                    raise GltfError('%s: node %d: bad or shared child %d' % (g.path, i, c))
                self.parent[c] = i

    def time_range(self):
        if not self.anim:
            return (0.0, 0.0)
        lo, hi = math.inf, -math.inf
        for s in self.anim['samplers']:
            times = [e[0] for e in self.g.floats(s['input'])]
            if times:
                lo, hi = min(lo, min(times)), max(hi, max(times))
        return (lo, hi) if lo <= hi else (0.0, 0.0)

    def pose(self, t):
        """Local TRS overrides and morph weights at time t."""
        trs, weights = {}, {}
        if not self.anim:
            return trs, weights
        for ch in self.anim.get('channels', []):
            tgt = ch.get('target', {})
            node = tgt.get('node')
            path = tgt.get('path')
            if node is None or path not in ('translation', 'rotation', 'scale', 'weights'):
                continue
            smp = self.anim['samplers'][ch['sampler']]
            interp = smp.get('interpolation', 'LINEAR')
            times = [e[0] for e in self.g.floats(smp['input'])]
            out = self.g.floats(smp['output'])
            if path == 'weights':
                flat = [v for e in out for v in e]
                per = 3 if interp == 'CUBICSPLINE' else 1
                nk = len(times) * per
                nw = len(flat) // nk if nk else 0
                values = [tuple(flat[i * nw:(i + 1) * nw]) for i in range(nk)]
                weights[node] = sample(times, values, interp, t, False)
            else:
                trs.setdefault(node, {})[path] = sample(times, out, interp, t, path == 'rotation')
        return trs, weights

    def local(self, i, trs):
        n = self.nodes[i]
        over = trs.get(i, {})
        if 'matrix' in n and not over:
            return mat_from_column_major(n['matrix'])
        return mat_trs(over.get('translation', n.get('translation', (0.0, 0.0, 0.0))),
                       over.get('rotation', n.get('rotation', (0.0, 0.0, 0.0, 1.0))),
                       over.get('scale', n.get('scale', (1.0, 1.0, 1.0))))

    def world_matrices(self, trs):
        world = {}

        def get(i, depth=0):
            if i in world:
                return world[i]
            if depth > len(self.nodes):
                raise GltfError('%s: node hierarchy has a cycle at node %d' % (self.g.path, i))
            m = self.local(i, trs)
            if i in self.parent:
                m = mat_mul(get(self.parent[i], depth + 1), m)
            world[i] = m
            return m

        for i in range(len(self.nodes)):
            get(i)
        return world

    def instances(self):
        """Mesh-carrying nodes reachable from the scene, in node index order.

        glTF defines no order of mesh instances; this is the order rtpack
        gives its objects (seen in its extract output: a scene listing nodes
        [2, 1, 0] still yields node 0's object first), so the two OBJ files
        can be compared object by object."""
        order, seen = [], set()
        stack = list(reversed(self.roots))
        while stack:
            i = stack.pop()
            if i in seen:
                raise GltfError('%s: node %d reached twice (cycle or shared child)' % (self.g.path, i))
            seen.add(i)
            if 'mesh' in self.nodes[i]:
                order.append(i)
            stack.extend(reversed(self.nodes[i].get('children', [])))
        return sorted(order)

    def evaluate(self, t):
        """[(name, [(x,y,z)...], [(a,b,c)...])] per mesh instance."""
        g = self.g
        doc = g.doc
        trs, anim_weights = self.pose(t)
        world = self.world_matrices(trs)
        result = []
        for ni in self.instances():
            node = self.nodes[ni]
            mi = node['mesh']
            mesh = doc['meshes'][mi]
            skin = doc['skins'][node['skin']] if 'skin' in node else None
            joint_mats = None
            if skin is not None:
                joints = skin['joints']
                if 'inverseBindMatrices' in skin:
                    ibm = [mat_from_column_major(e) for e in g.floats(skin['inverseBindMatrices'])]
                else:
                    ibm = [IDENTITY] * len(joints)
                joint_mats = [mat_mul(world[j], ibm[k]) for k, j in enumerate(joints)]
            mw = world[ni]
            flip = skin is None and mat_det3(mw) < 0
            wts = anim_weights.get(ni, node.get('weights', mesh.get('weights')))
            verts, tris = [], []
            for prim in mesh['primitives']:
                if 'KHR_draco_mesh_compression' in prim.get('extensions', {}):
                    raise GltfError('%s: mesh %d: KHR_draco_mesh_compression is not supported here' % (g.path, mi))
                attrs = prim['attributes']
                pos = [tuple(float(c) for c in e) for e in g.floats(attrs['POSITION'])]
                nv = len(pos)
                targets = prim.get('targets', [])
                if targets:
                    w = list(wts) if wts is not None else [0.0] * len(targets)
                    for k, tg in enumerate(targets):
                        if k >= len(w) or w[k] == 0.0 or 'POSITION' not in tg:
                            continue
                        d = g.floats(tg['POSITION'])
                        wk = w[k]
                        pos = [(p[0] + wk * q[0], p[1] + wk * q[1], p[2] + wk * q[2]) for p, q in zip(pos, d)]
                sets = []
                s = 0
                while joint_mats is not None and ('JOINTS_%d' % s) in attrs and ('WEIGHTS_%d' % s) in attrs:
                    sets.append((g.accessor(attrs['JOINTS_%d' % s]), g.floats(attrs['WEIGHTS_%d' % s])))
                    s += 1
                base = len(verts)
                if sets:
                    for v in range(nv):
                        m = [0.0] * 12
                        total = 0.0
                        for jn, wt in sets:
                            for j, w in zip(jn[v], wt[v]):
                                if w == 0.0:
                                    continue
                                jm = joint_mats[int(j)]
                                total += w
                                for c in range(12):
                                    m[c] += w * jm[c]
                        if total > 0.0:
                            m = [c / total for c in m]
                        else:
                            m = IDENTITY[:12]
                        verts.append(xform(m, pos[v]))
                else:
                    verts.extend(xform(mw, p) for p in pos)
                mode = prim.get('mode', 4)
                if 'indices' in prim:
                    idx = [e[0] for e in g.accessor(prim['indices'])]
                else:
                    idx = list(range(nv))
                if mode in (4, 5, 6):
                    for i in idx:
                        if not (0 <= i < nv):
                            raise GltfError('%s: mesh %d: index %d >= vertex count %d' % (g.path, mi, i, nv))
                if mode == 4:
                    prim_tris = [(idx[i], idx[i + 1], idx[i + 2]) for i in range(0, len(idx) - 2, 3)]
                elif mode == 5:
                    prim_tris = [(idx[i], idx[i + 1 + i % 2], idx[i + 2 - i % 2]) for i in range(len(idx) - 2)]
                elif mode == 6:
                    prim_tris = [(idx[i + 1], idx[i + 2], idx[0]) for i in range(len(idx) - 2)]
                else:
                    prim_tris = []
                for a, b, c in prim_tris:
                    tris.append((base + a, base + c, base + b) if flip else (base + a, base + b, base + c))
            if tris:  # an instance without triangles (points, lines) is no object
                result.append(('node%d/%s' % (ni, mesh.get('name') or 'mesh%d' % mi), verts, tris))
        return result


def write_obj(path, objects, header):
    lines = ['# ' + header]
    base = 1
    for name, verts, tris in objects:
        lines.append('o ' + ''.join('_' if (c <= ' ' or c in '#\\' or c == '\x7f') else c for c in name))
        lines.extend('v %.9g %.9g %.9g' % p for p in verts)
        lines.extend('f %d %d %d' % (a + base, b + base, c + base) for a, b, c in tris)
        base += len(verts)
    text = '\n'.join(lines) + '\n'
    if path in (None, '-'):
        sys.stdout.write(text)
    else:
        tmp = path + '.tmp.%d' % os.getpid()
        with open(tmp, 'w') as f:
            f.write(text)
        os.replace(tmp, path)


# ---- OBJ comparison ------------------------------------------------------------

def read_obj(path):
    """[(name, verts, tris)] with tris as 0-based indices local to the object."""
    objs, allv, cur = [], [], None
    with open(path) as f:
        for line in f:
            p = line.split()
            if not p:
                continue
            if p[0] == 'o':
                cur = [' '.join(p[1:]), len(allv), []]
                objs.append(cur)
            elif p[0] == 'v':
                allv.append((float(p[1]), float(p[2]), float(p[3])))
            elif p[0] == 'f':
                if cur is None:
                    cur = ['', 0, []]
                    objs.append(cur)
                cur[2].append(tuple(int(c.split('/')[0]) - 1 for c in p[1:4]))
    out = []
    for k, (name, first, tris) in enumerate(objs):
        end = objs[k + 1][1] if k + 1 < len(objs) else len(allv)
        out.append((name, allv[first:end], [tuple(i - first for i in t) for t in tris]))
    return out


def canon(t):
    """Cyclic rotation with the smallest index first (keeps the winding)."""
    k = t.index(min(t))
    return t[k:] + t[:k]


def dist(a, b):
    return max(abs(a[0] - b[0]), abs(a[1] - b[1]), abs(a[2] - b[2]))


def match_triangles(va, ta, vb, tb, tol):
    """Triangle sets compared by position (any vertex order or dedup): each
    triangle of A is matched to an unused triangle of B with the same
    winding. Returns (max difference, unmatched count)."""
    cell = max(tol * 8, 1e-12)

    def key(c):
        return (math.floor(c[0] / cell), math.floor(c[1] / cell), math.floor(c[2] / cell))

    def centroid(vs, t):
        return tuple((vs[t[0]][i] + vs[t[1]][i] + vs[t[2]][i]) / 3 for i in range(3))

    grid = {}
    for k, t in enumerate(tb):
        grid.setdefault(key(centroid(vb, t)), []).append(k)
    used = [False] * len(tb)
    worst, unmatched = 0.0, 0
    for t in ta:
        c = key(centroid(va, t))
        best, bestk = math.inf, -1
        for dx in (-1, 0, 1):
            for dy in (-1, 0, 1):
                for dz in (-1, 0, 1):
                    for k in grid.get((c[0] + dx, c[1] + dy, c[2] + dz), ()):
                        if used[k]:
                            continue
                        u = tb[k]
                        for r in range(3):
                            d = max(dist(va[t[i]], vb[u[(i + r) % 3]]) for i in range(3))
                            if d < best:
                                best, bestk = d, k
        if bestk < 0 or best > tol:
            unmatched += 1
        else:
            used[bestk] = True
            worst = max(worst, best)
    return worst, unmatched


def compare(ref_path, test_path, rel):
    return compare_objects(read_obj(ref_path), read_obj(test_path), rel)


def compare_objects(a, b, rel):
    """a: the reference [(name, verts, tris)], b: the file under test."""
    allv = [v for _, vs, _ in a for v in vs]
    if allv:
        lo = [min(v[i] for v in allv) for i in range(3)]
        hi = [max(v[i] for v in allv) for i in range(3)]
        diag = math.sqrt(sum((h - l) ** 2 for h, l in zip(hi, lo)))
    else:
        diag = 0.0
    tol = rel * diag
    ok = True
    worst = 0.0
    msgs = []
    if len(a) != len(b):
        msgs.append('object count %d (reference) vs %d' % (len(a), len(b)))
        ok = False
    for k, ((na, va, ta), (nb, vb, tb)) in enumerate(zip(a, b)):
        if len(ta) != len(tb):
            msgs.append('object %d (%s / %s): %d vs %d triangles' % (k, na, nb, len(ta), len(tb)))
            ok = False
            continue
        how = 'vertex by vertex'
        if len(va) == len(vb) and sorted(map(canon, ta)) == sorted(map(canon, tb)):
            d = max((dist(p, q) for p, q in zip(va, vb)), default=0.0)
            bad = 0
        else:
            how = 'as triangle sets'
            d, bad = match_triangles(va, ta, vb, tb, tol)
            if bad:
                msgs.append('object %d (%s): %d of %d triangles unmatched within %.3g' % (k, na, bad, len(ta), tol))
                ok = False
        worst = max(worst, d)
        if d > tol:
            ok = False
        msgs.append('object %d (%s / %s): %d vertices, %d triangles, max diff %.3g (%s)'
                    % (k, na, nb, len(va), len(ta), d, how))
    rel_worst = worst / diag if diag > 0 else 0.0
    msgs.append('max diff %.6g = %.3g x diagonal %.6g (limit %.3g)' % (worst, rel_worst, diag, rel))
    return ok, worst, rel_worst, msgs


def main(argv):
    ap = argparse.ArgumentParser(description=__doc__.split('\n')[0])
    ap.add_argument('file', nargs='?')
    ap.add_argument('--time', type=float)
    ap.add_argument('--frame', type=int)
    ap.add_argument('--fps', type=float, default=30.0)
    ap.add_argument('--animation', type=int)
    ap.add_argument('--scene', type=int)
    ap.add_argument('-o', '--output')
    ap.add_argument('--info', action='store_true')
    ap.add_argument('--compare', nargs=2, metavar=('REF', 'TEST'))
    ap.add_argument('--check', metavar='TEST.obj', help='compare the evaluation with TEST.obj (exit 1 beyond --rel)')
    ap.add_argument('--rel', type=float, default=1e-4)
    ap.add_argument('-q', '--quiet', action='store_true')
    a = ap.parse_args(argv)
    try:
        if a.compare:
            ok, _, _, msgs = compare(a.compare[0], a.compare[1], a.rel)
            if not a.quiet or not ok:
                print('\n'.join(msgs))
            return 0 if ok else 1
        if not a.file:
            ap.error('FILE is required')
        ev = Evaluator(Gltf(a.file), a.animation, a.scene)
        t0, t1 = ev.time_range()
        if a.info:
            anims = ev.g.doc.get('animations', [])
            print('animations %d; chosen: t0 %.9g t1 %.9g' % (len(anims), t0, t1))
            for i, inst in enumerate(ev.instances()):
                print('instance %d: node %d' % (i, inst))
            return 0
        if a.time is not None:
            t = a.time
        elif a.frame is not None:
            t = t0 + a.frame / a.fps
        else:
            ap.error('--time T or --frame N is required')
        objs = ev.evaluate(t)
        if a.output or not a.check:
            write_obj(a.output, objs, 'gltf_eval.py: %s at t = %.9g' % (os.path.basename(a.file), t))
        if a.check:
            ok, _, _, msgs = compare_objects(objs, read_obj(a.check), a.rel)
            if not a.quiet or not ok:
                print('\n'.join(msgs))
            return 0 if ok else 1
        return 0
    except (GltfError, OSError, KeyError, IndexError, ValueError, struct.error) as e:
        print('gltf_eval.py: %s: %s' % (type(e).__name__, e), file=sys.stderr)
        return 3


if __name__ == '__main__':
    sys.exit(main(sys.argv[1:]))
