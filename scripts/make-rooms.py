#!/usr/bin/python3
"""Writes the made rooms of tests/scenes/ (glTF 2.0, one-sided Lambertian walls facing in, KHR_lights_punctual):

- point-room.gltf: a closed 4 x 3 x 4 m room, red and green side walls, a point light 0.4 m under the ceiling (the
  ceiling's hot spot lights the rest);
- plate-room.gltf: the same room with a double-sided 1.5 m plate hanging 1.2 m under the ceiling, under the light;
- two-rooms.gltf: two 4 x 2.8 x 4 m rooms joined by a 0.8 x 2.2 m door in a 0.2 m wall, the light in room A only,
  so that room B is lit only through the door.

Standard library only: python3 scripts/make-rooms.py [DIR] (default tests/scenes).
"""
import base64
import json
import os
import struct
import sys

MATERIALS = {
    "white": {"color": (0.75, 0.75, 0.75)},
    "red": {"color": (0.7, 0.1, 0.1)},
    "green": {"color": (0.1, 0.6, 0.1)},
    "plate": {"color": (0.6, 0.6, 0.6), "doubleSided": True},
}


class Mesh:
    """Quads by material; each quad's corners counter-clockwise seen from the side it faces."""

    def __init__(self):
        self.quads = {}

    def add(self, material, corners):
        self.quads.setdefault(material, []).append(corners)


def rect(axis, at, lo, hi, facing):
    """The rectangle where coordinate `axis` is `at`, the other two (in x, y, z order) from lo to hi, facing +axis
    (facing = 1) or -axis (facing = -1)."""
    u, v = [a for a in range(3) if a != axis]

    def point(a, b):
        p = [0.0, 0.0, 0.0]
        p[axis], p[u], p[v] = at, a, b
        return tuple(p)

    corners = [point(lo[0], lo[1]), point(hi[0], lo[1]), point(hi[0], hi[1]), point(lo[0], hi[1])]
    # (u, v, axis) is right-handed for axis y only when u = x, v = z, which runs clockwise seen from +y.
    right_handed = (u, v) != (0, 2)
    if (facing > 0) != right_handed:
        corners.reverse()
    return corners


def room(mesh, lo, hi, walls, skip=()):
    """The six faces of the box [lo, hi] facing in; walls: material per face name (white otherwise)."""
    faces = {
        "floor": (1, lo[1], (lo[0], lo[2]), (hi[0], hi[2]), 1),
        "ceiling": (1, hi[1], (lo[0], lo[2]), (hi[0], hi[2]), -1),
        "left": (0, lo[0], (lo[1], lo[2]), (hi[1], hi[2]), 1),
        "right": (0, hi[0], (lo[1], lo[2]), (hi[1], hi[2]), -1),
        "back": (2, lo[2], (lo[0], lo[1]), (hi[0], hi[1]), 1),
        "front": (2, hi[2], (lo[0], lo[1]), (hi[0], hi[1]), -1),
    }
    for name, (axis, at, a, b, facing) in faces.items():
        if name not in skip:
            mesh.add(walls.get(name, "white"), rect(axis, at, a, b, facing))


def write(path, nodes, lights):
    data = bytearray()
    views, accessors, meshes, gltf_nodes = [], [], [], []
    names = list(MATERIALS)
    for name, mesh in nodes:
        primitives = []
        for material, quads in mesh.quads.items():
            positions = [p for q in quads for p in q]
            indices = [i for k in range(len(quads)) for i in (4 * k, 4 * k + 1, 4 * k + 2, 4 * k, 4 * k + 2, 4 * k + 3)]
            views.append({"buffer": 0, "byteOffset": len(data), "byteLength": 12 * len(positions)})
            for p in positions:
                data += struct.pack("<3f", *p)
            accessors.append({"bufferView": len(views) - 1, "componentType": 5126, "count": len(positions),
                              "type": "VEC3", "min": [min(p[a] for p in positions) for a in range(3)],
                              "max": [max(p[a] for p in positions) for a in range(3)]})
            views.append({"buffer": 0, "byteOffset": len(data), "byteLength": 4 * len(indices)})
            for i in indices:
                data += struct.pack("<I", i)
            accessors.append({"bufferView": len(views) - 1, "componentType": 5125, "count": len(indices),
                              "type": "SCALAR"})
            primitives.append({"attributes": {"POSITION": len(accessors) - 2}, "indices": len(accessors) - 1,
                               "material": names.index(material)})
        meshes.append({"name": name, "primitives": primitives})
        gltf_nodes.append({"name": name, "mesh": len(meshes) - 1})
    for i, (position, _) in enumerate(lights):
        gltf_nodes.append({"name": "light %d" % i, "translation": list(position),
                           "extensions": {"KHR_lights_punctual": {"light": i}}})
    gltf = {
        "asset": {"version": "2.0", "generator": "irvol scripts/make-rooms.py"},
        "extensionsUsed": ["KHR_lights_punctual"],
        "extensions": {"KHR_lights_punctual": {"lights": [
            {"type": "point", "color": [1.0, 1.0, 1.0], "intensity": intensity} for _, intensity in lights]}},
        "scene": 0,
        "scenes": [{"nodes": list(range(len(gltf_nodes)))}],
        "nodes": gltf_nodes,
        "meshes": meshes,
        "materials": [{"name": n, "doubleSided": m.get("doubleSided", False),
                       "pbrMetallicRoughness": {"baseColorFactor": list(m["color"]) + [1.0], "metallicFactor": 0.0}}
                      for n, m in MATERIALS.items()],
        "buffers": [{"byteLength": len(data),
                     "uri": "data:application/octet-stream;base64," + base64.b64encode(bytes(data)).decode()}],
        "bufferViews": views,
        "accessors": accessors,
    }
    with open(path, "w") as f:
        json.dump(gltf, f, indent=1)
        f.write("\n")


def main():
    out = sys.argv[1] if len(sys.argv) > 1 else os.path.join(os.path.dirname(__file__), "..", "tests", "scenes")
    os.makedirs(out, exist_ok=True)
    light = ((2.0, 2.6, 2.0), 8.0)

    walls = Mesh()
    room(walls, (0, 0, 0), (4, 3, 4), {"left": "red", "right": "green"})
    write(os.path.join(out, "point-room.gltf"), [("room", walls)], [light])

    plate = Mesh()
    plate.add("plate", rect(1, 1.8, (1.25, 1.25), (2.75, 2.75), 1))
    write(os.path.join(out, "plate-room.gltf"), [("room", walls), ("plate", plate)], [light])

    height, door_z, door_height = 2.8, (1.6, 2.4), 2.2
    a, b, wall = Mesh(), Mesh(), Mesh()
    room(a, (0, 0, 0), (4, height, 4), {"left": "red"}, skip=("right",))
    room(b, (4.2, 0, 0), (8.2, height, 4), {"right": "green"}, skip=("left",))
    for x, facing in ((4.0, -1), (4.2, 1)):  # room A's side of the wall, room B's
        for lo, hi in (((0, 0), (height, door_z[0])), ((0, door_z[1]), (height, 4)),
                       ((door_height, door_z[0]), (height, door_z[1]))):
            wall.add("white", rect(0, x, lo, hi, facing))
    wall.add("white", rect(2, door_z[0], (4.0, 0), (4.2, door_height), 1))   # the door's jambs face into it
    wall.add("white", rect(2, door_z[1], (4.0, 0), (4.2, door_height), -1))
    wall.add("white", rect(1, door_height, (4.0, door_z[0]), (4.2, door_z[1]), -1))  # the lintel
    wall.add("white", rect(1, 0, (4.0, door_z[0]), (4.2, door_z[1]), 1))  # the floor under the door
    write(os.path.join(out, "two-rooms.gltf"), [("room A", a), ("room B", b), ("wall", wall)],
          [((2.0, 2.3, 2.0), 8.0)])


if __name__ == "__main__":
    main()
