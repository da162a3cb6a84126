#!/usr/bin/env python3
"""Writes the glTF seed corpus of fuzz_gltf into fuzz/corpus/gltf/ (the files are committed; rerun after a change).

Small scenes written for this corpus: every buffer is a base64 data URI or a GLB BIN chunk, since the fuzz target
loads each input as a single file. Most seeds are valid and load with `irvol simulate`; the ones named invalid_*
are meant to be refused with a clear error (they start the fuzzer near the loader's checks).
Usage: fuzz/corpus/make_gltf_seeds.py [OUTPUT_DIR]
"""
import base64
import json
import math
import os
import struct
import sys

FLOAT, SHORT, UBYTE, USHORT, UINT = 5126, 5122, 5121, 5123, 5125
ARRAY_BUFFER, ELEMENT_ARRAY_BUFFER = 34962, 34963


class Builder:
    """One buffer, its bufferViews and accessors, and the document around them."""

    def __init__(self):
        self.data = bytearray()
        self.doc = {"asset": {"version": "2.0", "generator": "irvol fuzz/corpus/make_gltf_seeds.py"},
                    "buffers": [], "bufferViews": [], "accessors": [], "meshes": [], "nodes": []}

    def _view(self, payload, target=None, stride=None):
        while len(self.data) % 4:
            self.data.append(0)
        view = {"buffer": 0, "byteOffset": len(self.data), "byteLength": len(payload)}
        if target is not None:
            view["target"] = target
        if stride is not None:
            view["byteStride"] = stride
        self.data += payload
        self.doc["bufferViews"].append(view)
        return len(self.doc["bufferViews"]) - 1

    def vec3(self, points):
        payload = b"".join(struct.pack("<3f", *p) for p in points)
        view = self._view(payload, ARRAY_BUFFER)
        return self.accessor(view, FLOAT, "VEC3", len(points),
                             min=[min(p[a] for p in points) for a in range(3)],
                             max=[max(p[a] for p in points) for a in range(3)])

    def interleaved(self, points, normals):
        """POSITION and NORMAL in one bufferView with byteStride 24."""
        payload = b"".join(struct.pack("<6f", *p, *n) for p, n in zip(points, normals))
        view = self._view(payload, ARRAY_BUFFER, stride=24)
        position = self.accessor(view, FLOAT, "VEC3", len(points),
                                 min=[min(p[a] for p in points) for a in range(3)],
                                 max=[max(p[a] for p in points) for a in range(3)])
        normal = self.accessor(view, FLOAT, "VEC3", len(points), byteOffset=12)
        return position, normal

    def times(self, seconds):
        """An animation sampler's input: SCALAR FLOAT keyframe times, with the min and max the spec requires."""
        view = self._view(struct.pack("<%df" % len(seconds), *seconds))
        return self.accessor(view, FLOAT, "SCALAR", len(seconds), min=[min(seconds)], max=[max(seconds)])

    def keyframes(self, values, kind, component=FLOAT):
        """An animation sampler's output: `values` flattened, as VEC3 or VEC4 of FLOAT or normalized SHORT."""
        fmt = {FLOAT: "f", SHORT: "h"}[component]
        view = self._view(struct.pack("<%d%s" % (len(values), fmt), *values))
        extra = {"normalized": True} if component != FLOAT else {}
        return self.accessor(view, component, kind, len(values) // {"VEC3": 3, "VEC4": 4}[kind], **extra)

    def indices(self, values, component=USHORT):
        fmt = {UBYTE: "B", USHORT: "H", UINT: "I"}[component]
        view = self._view(struct.pack("<%d%s" % (len(values), fmt), *values), ELEMENT_ARRAY_BUFFER)
        return self.accessor(view, component, "SCALAR", len(values))

    def accessor(self, view, component, kind, count, **extra):
        self.doc["accessors"].append(dict({"bufferView": view, "componentType": component, "type": kind,
                                           "count": count}, **extra))
        return len(self.doc["accessors"]) - 1

    def mesh(self, primitives, name=None):
        mesh = {"primitives": primitives}
        if name:
            mesh["name"] = name
        self.doc["meshes"].append(mesh)
        return len(self.doc["meshes"]) - 1

    def node(self, **fields):
        self.doc["nodes"].append(fields)
        return len(self.doc["nodes"]) - 1

    def scene(self, roots):
        self.doc["scenes"] = [{"nodes": roots}]
        self.doc["scene"] = 0

    def gltf(self):
        """The document with its buffer as a base64 data URI."""
        doc = json.loads(json.dumps(self.doc))
        doc["buffers"] = [{"byteLength": len(self.data),
                           "uri": "data:application/octet-stream;base64," +
                                  base64.b64encode(bytes(self.data)).decode("ascii")}]
        return (json.dumps(doc, indent=1) + "\n").encode("utf-8")

    def glb(self):
        """The document and its buffer as a GLB container (JSON chunk, BIN chunk)."""
        doc = json.loads(json.dumps(self.doc))
        doc["buffers"] = [{"byteLength": len(self.data)}]
        text = json.dumps(doc, separators=(",", ":")).encode("utf-8")
        text += b" " * (-len(text) % 4)
        binary = bytes(self.data) + b"\0" * (-len(self.data) % 4)
        body = struct.pack("<II", len(text), 0x4E4F534A) + text + struct.pack("<II", len(binary), 0x004E4942) + binary
        return struct.pack("<III", 0x46546C67, 2, 12 + len(body)) + body


def box(lo, hi):
    """A closed axis-aligned box: 8 corners, 12 triangles wound outwards."""
    corners = [(hi[0] if c & 1 else lo[0], hi[1] if c & 2 else lo[1], hi[2] if c & 4 else lo[2]) for c in range(8)]
    faces = [(0, 2, 3, 1), (4, 5, 7, 6), (0, 1, 5, 4), (2, 6, 7, 3), (0, 4, 6, 2), (1, 3, 7, 5)]
    indices = []
    for a, b, c, d in faces:
        indices += [a, b, c, a, c, d]
    return corners, indices


def room(size=2.0):
    """An open-fronted room (floor, ceiling, back and side walls) as an indexed mesh: light stays inside."""
    s = size
    quads = [
        [(0, 0, 0), (s, 0, 0), (s, 0, s), (0, 0, s)],  # floor
        [(0, s, 0), (0, s, s), (s, s, s), (s, s, 0)],  # ceiling
        [(0, 0, 0), (0, s, 0), (s, s, 0), (s, 0, 0)],  # back wall
        [(0, 0, 0), (0, 0, s), (0, s, s), (0, s, 0)],  # left wall
        [(s, 0, 0), (s, s, 0), (s, s, s), (s, 0, s)],  # right wall
    ]
    points, indices = [], []
    for q in quads:
        base = len(points)
        points += q
        indices += [base, base + 1, base + 2, base, base + 2, base + 3]
    return points, indices


def triangle():
    b = Builder()
    position = b.vec3([(0, 0, 0), (1, 0, 0), (0, 1, 0)])
    b.mesh([{"attributes": {"POSITION": position}}], "triangle")
    b.scene([b.node(mesh=0)])
    return b


def indexed_quad(component=USHORT):
    b = Builder()
    position = b.vec3([(-1, 0, -1), (1, 0, -1), (1, 0, 1), (-1, 0, 1)])
    index = b.indices([0, 2, 1, 0, 3, 2], component)
    b.mesh([{"attributes": {"POSITION": position}, "indices": index, "mode": 4}], "quad")
    b.scene([b.node(mesh=0)])
    return b


def hierarchy():
    """A parent with translation, rotation and scale, children with a matrix and with TRS, one mesh used twice."""
    b = Builder()
    corners, indices = box((-0.5, -0.5, -0.5), (0.5, 0.5, 0.5))
    b.mesh([{"attributes": {"POSITION": b.vec3(corners)}, "indices": b.indices(indices)}], "cube")
    half = math.sqrt(0.5)
    matrix = [1, 0, 0, 0, 0, 1, 0, 0, 0, 0, 1, 0, 2, 0, 0, 1]  # column-major: translation (2, 0, 0)
    left = b.node(name="left", mesh=0, matrix=matrix)
    right = b.node(name="right", mesh=0, translation=[-2, 0.5, 0], scale=[0.5, 1, 2])
    grandchild = b.node(name="grandchild", mesh=0, translation=[0, 1.5, 0], rotation=[0, 0, half, half])
    top = b.node(name="top", children=[left, right, grandchild], translation=[0, 1, 0], rotation=[0, half, 0, half],
                 scale=[1.5, 1.5, 1.5])
    b.scene([top])
    return b


def point_lights():
    """A room lit by two KHR_lights_punctual point lights, one of them in a child node."""
    b = Builder()
    points, indices = room()
    b.mesh([{"attributes": {"POSITION": b.vec3(points)}, "indices": b.indices(indices)}], "room")
    b.doc["extensionsUsed"] = ["KHR_lights_punctual"]
    b.doc["extensions"] = {"KHR_lights_punctual": {"lights": [
        {"type": "point", "name": "warm", "color": [1.0, 0.8, 0.6], "intensity": 40.0},
        {"type": "point", "name": "cool", "color": [0.6, 0.7, 1.0], "intensity": 15.0, "range": 5.0},
    ]}}
    warm = b.node(name="warm", translation=[1.0, 1.7, 1.0], extensions={"KHR_lights_punctual": {"light": 0}})
    cool = b.node(name="cool", translation=[-0.5, 0, 0], extensions={"KHR_lights_punctual": {"light": 1}})
    holder = b.node(name="holder", translation=[1.0, 0.6, 1.2], children=[cool])
    b.scene([b.node(name="room", mesh=0), warm, holder])
    return b


def other_lights():
    """A spot and a directional light beside a point light: only point lights inject."""
    b = point_lights()
    lights = b.doc["extensions"]["KHR_lights_punctual"]["lights"]
    lights.append({"type": "spot", "color": [1, 1, 1], "intensity": 10, "spot": {"innerConeAngle": 0.2,
                                                                                  "outerConeAngle": 0.6}})
    lights.append({"type": "directional", "color": [1, 1, 0.9], "intensity": 3})
    spot = b.node(name="spot", translation=[0.5, 1.5, 0.5], extensions={"KHR_lights_punctual": {"light": 2}})
    sun = b.node(name="sun", rotation=[-0.5, 0, 0, 0.866], extensions={"KHR_lights_punctual": {"light": 3}})
    b.doc["scenes"][0]["nodes"] += [spot, sun]
    return b


def materials():
    """Two primitives with baseColorFactor materials and one with the default material."""
    b = Builder()
    floor = b.vec3([(0, 0, 0), (2, 0, 0), (2, 0, 2), (0, 0, 2)])
    wall = b.vec3([(0, 0, 0), (0, 2, 0), (2, 2, 0), (2, 0, 0)])
    side = b.vec3([(0, 0, 0), (0, 0, 2), (0, 2, 2), (0, 2, 0)])
    quad = b.indices([0, 1, 2, 0, 2, 3])
    b.doc["materials"] = [
        {"name": "red", "pbrMetallicRoughness": {"baseColorFactor": [0.8, 0.1, 0.1, 1.0], "metallicFactor": 0.0}},
        {"name": "green", "pbrMetallicRoughness": {"baseColorFactor": [0.1, 0.7, 0.1, 0.5], "roughnessFactor": 1.0},
         "doubleSided": True, "emissiveFactor": [0.0, 0.1, 0.0]},
    ]
    b.mesh([{"attributes": {"POSITION": floor}, "indices": quad, "material": 0},
            {"attributes": {"POSITION": wall}, "indices": quad, "material": 1},
            {"attributes": {"POSITION": side}, "indices": quad}], "colored")
    b.scene([b.node(mesh=0)])
    return b


def interleaved_normals():
    """POSITION and NORMAL interleaved in one bufferView (byteStride), with 8-bit indices."""
    b = Builder()
    corners, indices = box((0, 0, 0), (1, 2, 1))
    normals = [tuple(2 * ((c >> a) & 1) - 1 for a in range(3)) for c in range(8)]
    position, normal = b.interleaved(corners, normals)
    b.mesh([{"attributes": {"POSITION": position, "NORMAL": normal}, "indices": b.indices(indices, UBYTE)}], "pillar")
    b.scene([b.node(mesh=0)])
    return b


def two_scenes():
    """Two scenes, the default one (scene 1) with a light; nodes outside it are ignored."""
    b = point_lights()
    corners, indices = box((5, 5, 5), (6, 6, 6))
    b.mesh([{"attributes": {"POSITION": b.vec3(corners)}, "indices": b.indices(indices, UINT)}], "far box")
    far = b.node(name="far", mesh=1)
    b.doc["scenes"] = [{"name": "unused", "nodes": [far]}, b.doc["scenes"][0]]
    b.doc["scene"] = 1
    return b


def no_scene():
    """Neither scenes nor scene: the loader takes the root nodes."""
    b = triangle()
    del b.doc["scenes"]
    del b.doc["scene"]
    return b


def mixed_modes():
    """A triangle list beside POINTS, LINES and a TRIANGLE_STRIP (warned about and skipped)."""
    b = Builder()
    position = b.vec3([(0, 0, 0), (1, 0, 0), (0, 1, 0), (1, 1, 0)])
    b.mesh([{"attributes": {"POSITION": position}, "mode": 4, "indices": b.indices([0, 1, 2])},
            {"attributes": {"POSITION": position}, "mode": 0},
            {"attributes": {"POSITION": position}, "mode": 1},
            {"attributes": {"POSITION": position}, "mode": 5}], "modes")
    b.scene([b.node(mesh=0)])
    return b


def animated():
    """A room with a cube and a point light under a parent moved by LINEAR keyframes, the cube turned by a
    CUBICSPLINE rotation and scaled in STEPs; a second animation turns the light's holder with normalized SHORT
    quaternions. Both run from 0 to 1 s, so the fuzz target's 0.5 s poses them half way."""
    b = point_lights()
    corners, indices = box((-0.25, -0.25, -0.25), (0.25, 0.25, 0.25))
    b.mesh([{"attributes": {"POSITION": b.vec3(corners)}, "indices": b.indices(indices)}], "cube")
    cube = b.node(name="cube", mesh=1, translation=[0, 0.3, 0])
    lamp = b.node(name="lamp", translation=[0, 0.8, 0], extensions={"KHR_lights_punctual": {"light": 0}})
    mover = b.node(name="mover", translation=[1.0, 0.5, 1.0], children=[cube, lamp])
    b.doc["scenes"][0]["nodes"].append(mover)
    half = math.sqrt(0.5)
    t3, t2 = b.times([0.0, 0.5, 1.0]), b.times([0.0, 1.0])
    slide = b.keyframes([0.8, 0.5, 1.0, 1.2, 0.5, 1.0, 1.0, 0.5, 0.6], "VEC3")
    # CUBICSPLINE: in-tangent, value, out-tangent per keyframe.
    turn = b.keyframes([0, 0, 0, 0, 0, 0, 0, 1, 0, 0.5, 0, 0,
                        0, -0.5, 0, 0, 0, half, 0, half, 0, 0, 0, 0], "VEC4")
    grow = b.keyframes([1, 1, 1, 1.5, 1.5, 1.5, 1, 1, 1], "VEC3")
    swing = b.keyframes([0, 0, 0, 32767, 0, 23170, 0, 23170], "VEC4", SHORT)
    b.doc["animations"] = [
        {"name": "move", "channels": [
            {"sampler": 0, "target": {"node": mover, "path": "translation"}},
            {"sampler": 1, "target": {"node": cube, "path": "rotation"}},
            {"sampler": 2, "target": {"node": cube, "path": "scale"}}],
         "samplers": [{"input": t3, "output": slide},
                      {"input": t2, "output": turn, "interpolation": "CUBICSPLINE"},
                      {"input": t3, "output": grow, "interpolation": "STEP"}]},
        {"name": "swing", "channels": [{"sampler": 0, "target": {"node": 2, "path": "rotation"}}],
         "samplers": [{"input": t2, "output": swing}]},
    ]
    return b


def invalid_index_out_of_range():
    b = indexed_quad()
    b.data[-2:] = struct.pack("<H", 9)  # the last index names vertex 9 of 4
    return b


def invalid_points_only():
    b = triangle()
    b.doc["meshes"][0]["primitives"][0]["mode"] = 0
    return b


def invalid_accessor_overrun():
    b = triangle()
    b.doc["accessors"][0]["count"] = 30  # 30 vertices in a bufferView of 3
    return b


def main():
    out = sys.argv[1] if len(sys.argv) > 1 else os.path.join(os.path.dirname(os.path.abspath(__file__)), "gltf")
    os.makedirs(out, exist_ok=True)
    seeds = {
        "triangle.gltf": triangle().gltf(),
        "triangle.glb": triangle().glb(),
        "indexed_quad.gltf": indexed_quad().gltf(),
        "indexed_quad_uint32.glb": indexed_quad(UINT).glb(),
        "hierarchy.gltf": hierarchy().gltf(),
        "hierarchy.glb": hierarchy().glb(),
        "point_lights.gltf": point_lights().gltf(),
        "point_lights.glb": point_lights().glb(),
        "spot_and_directional_lights.gltf": other_lights().gltf(),
        "materials.gltf": materials().gltf(),
        "interleaved_normals.glb": interleaved_normals().glb(),
        "two_scenes.gltf": two_scenes().gltf(),
        "no_scene.gltf": no_scene().gltf(),
        "mixed_modes.gltf": mixed_modes().gltf(),
        "animated.gltf": animated().gltf(),
        "invalid_index_out_of_range.gltf": invalid_index_out_of_range().gltf(),
        "invalid_points_only.gltf": invalid_points_only().gltf(),
        "invalid_accessor_overrun.glb": invalid_accessor_overrun().glb(),
        "invalid_truncated.glb": triangle().glb()[:40],
    }
    for name, data in sorted(seeds.items()):
        with open(os.path.join(out, name), "wb") as f:
            f.write(data)
    print("wrote %d seeds to %s" % (len(seeds), out))


if __name__ == "__main__":
    main()
