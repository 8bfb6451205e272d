#!/usr/bin/env python3
"""Writes the glTF test files of tests/gltf.rs with two writers that are not phongrt:

    pip install pygltflib==1.16.5 trimesh==5.2.5 numpy
    python3 tests/data/gltf/make.py        (from the repository root; rewrites the files below)

- scene.gltf (pygltflib, buffers as a data: URI) and scene.glb (the same document, binary chunk):
  a floor, a cube under a parent (TRS parent, matrix child), a flat strip without normals, an
  indexed fan, a points primitive beside the slab (skipped), five materials (metallic-roughness with
  KHR_materials_specular, specular-glossiness, unlit, emissive strength), a perspective and an
  orthographic camera, and one light of each KHR_lights_punctual kind.
- sparse.gltf and sparse_dense.gltf (pygltflib): the same two meshes, written once with sparse
  accessors and once with the substituted values spelled out: a 4 x 4 vertex grid whose base
  accessor is flat and whose sparse values (byte indices) lift four vertices into a ridge, and a
  triangle whose POSITION has no buffer view (zeros) and gets all three vertices from sparse
  values (short indices). phongrt must render the two files to the same bits, and trimesh (which
  does not read sparse accessors) checks the dense one.
- trimesh_scene.glb (trimesh's exporter): an icosphere and a box under two transforms, no camera
  and no light (phongrt frames it and adds a headlight).
"""
import math
import struct

import numpy as np
import pygltflib as g
import trimesh

HERE = __file__.rsplit("/", 1)[0] if "/" in __file__ else "."


def quat_axis(axis, deg):
    a = math.radians(deg) / 2
    s = math.sin(a)
    return [axis[0] * s, axis[1] * s, axis[2] * s, math.cos(a)]


def quat_mul(q, r):
    x1, y1, z1, w1 = q
    x2, y2, z2, w2 = r
    return [
        w1 * x2 + x1 * w2 + y1 * z2 - z1 * y2,
        w1 * y2 - x1 * z2 + y1 * w2 + z1 * x2,
        w1 * z2 + x1 * y2 - y1 * x2 + z1 * w2,
        w1 * w2 - x1 * x2 - y1 * y2 - z1 * z2,
    ]


class Blob:
    def __init__(self):
        self.data = bytearray()
        self.views = []
        self.accessors = []

    def add(self, fmt, values, ctype, atype, count, target=None, minmax=None):
        while len(self.data) % 4:
            self.data.append(0)
        off = len(self.data)
        raw = struct.pack("<" + fmt * len(values), *values)
        self.data += raw
        self.views.append(g.BufferView(buffer=0, byteOffset=off, byteLength=len(raw), target=target))
        acc = g.Accessor(bufferView=len(self.views) - 1, componentType=ctype, count=count, type=atype)
        if minmax:
            acc.min, acc.max = minmax
        self.accessors.append(acc)
        return len(self.accessors) - 1

    def positions(self, pts):
        flat = [c for p in pts for c in p]
        lo = [min(p[i] for p in pts) for i in range(3)]
        hi = [max(p[i] for p in pts) for i in range(3)]
        return self.add("f", flat, g.FLOAT, g.VEC3, len(pts), g.ARRAY_BUFFER, (lo, hi))

    def normals(self, ns):
        return self.add("f", [c for n in ns for c in n], g.FLOAT, g.VEC3, len(ns), g.ARRAY_BUFFER)

    def indices(self, ix, fmt, ctype):
        return self.add(fmt, ix, ctype, g.SCALAR, len(ix), g.ELEMENT_ARRAY_BUFFER)


def cube():
    pts, ns, ix = [], [], []
    for axis in range(3):
        for sign in (-1.0, 1.0):
            n = [0.0, 0.0, 0.0]
            n[axis] = sign
            u, v = (axis + 1) % 3, (axis + 2) % 3
            base = len(pts)
            for a, b in ((-1, -1), (1, -1), (1, 1), (-1, 1)):
                p = [0.0, 0.0, 0.0]
                p[axis] = 0.5 * sign
                p[u] = 0.5 * a
                p[v] = 0.5 * b
                pts.append(p)
                ns.append(n)
            quad = [base, base + 1, base + 2, base, base + 2, base + 3]
            if sign < 0:
                quad = [base, base + 2, base + 1, base, base + 3, base + 2]
            ix += quad
    return pts, ns, ix


def scene():
    b = Blob()
    # Floor: indexed (unsigned short), with normals.
    floor_p = [[-3, 0, -3], [3, 0, -3], [3, 0, 3], [-3, 0, 3]]
    floor = g.Primitive(
        attributes=g.Attributes(POSITION=b.positions(floor_p), NORMAL=b.normals([[0, 1, 0]] * 4)),
        indices=b.indices([0, 2, 1, 0, 3, 2], "H", g.UNSIGNED_SHORT),
        material=0,
    )
    cp, cn, ci = cube()
    cube_prim = g.Primitive(
        attributes=g.Attributes(POSITION=b.positions(cp), NORMAL=b.normals(cn)),
        indices=b.indices(ci, "I", g.UNSIGNED_INT),
        material=1,
    )
    # A strip without indices and without normals (flat faces), standing at x = -2.
    strip_p = [[-2, 0, -1], [-2, 1.5, -1], [-2, 0, 0], [-2, 1.2, 0], [-2, 0, 1], [-2, 1.5, 1]]
    strip = g.Primitive(attributes=g.Attributes(POSITION=b.positions(strip_p)), mode=g.TRIANGLE_STRIP, material=2)
    # A hexagon fan with byte indices, and a points primitive that is skipped.
    fan_p = [[0, 0, 0]] + [[0.6 * math.cos(k * math.pi / 3), 0.6 * math.sin(k * math.pi / 3), 0] for k in range(7)]
    fan = g.Primitive(
        attributes=g.Attributes(POSITION=b.positions(fan_p), NORMAL=b.normals([[0, 0, 1]] * 8)),
        indices=b.indices(list(range(8)), "B", g.UNSIGNED_BYTE),
        mode=g.TRIANGLE_FAN,
        material=3,
    )
    points = g.Primitive(attributes=g.Attributes(POSITION=b.positions(fan_p[:3])), mode=g.POINTS)
    # A glowing slab: emissive strength.
    slab_p = [[1.8, 0.01, 1.8], [2.6, 0.01, 1.8], [2.6, 0.01, 2.6], [1.8, 0.01, 2.6]]
    slab = g.Primitive(
        attributes=g.Attributes(POSITION=b.positions(slab_p), NORMAL=b.normals([[0, 1, 0]] * 4)),
        indices=b.indices([0, 2, 1, 0, 3, 2], "H", g.UNSIGNED_SHORT),
        material=4,
    )
    meshes = [
        g.Mesh(name="floor", primitives=[floor]),
        g.Mesh(name="cube", primitives=[cube_prim]),
        g.Mesh(name="strip", primitives=[strip]),
        g.Mesh(name="fan", primitives=[fan]),
        g.Mesh(name="slab", primitives=[slab, points]),
    ]
    materials = [
        g.Material(
            name="floor",
            pbrMetallicRoughness=g.PbrMetallicRoughness(baseColorFactor=[0.8, 0.8, 0.8, 1], metallicFactor=0, roughnessFactor=1),
            extensions={"KHR_materials_specular": {"specularFactor": 0.0}},
        ),
        g.Material(
            name="red",
            pbrMetallicRoughness=g.PbrMetallicRoughness(baseColorFactor=[0.8, 0.1, 0.1, 1], metallicFactor=0.3, roughnessFactor=0.4),
            extensions={"KHR_materials_specular": {"specularFactor": 0.5, "specularColorFactor": [1.0, 0.8, 0.6]}},
        ),
        g.Material(
            name="gloss",
            extensions={
                "KHR_materials_pbrSpecularGlossiness": {
                    "diffuseFactor": [0.2, 0.5, 0.3, 1],
                    "specularFactor": [0.3, 0.3, 0.3],
                    "glossinessFactor": 0.6,
                }
            },
        ),
        g.Material(
            name="unlit",
            pbrMetallicRoughness=g.PbrMetallicRoughness(baseColorFactor=[0.9, 0.7, 0.2, 1]),
            extensions={"KHR_materials_unlit": {}},
        ),
        g.Material(
            name="glow",
            emissiveFactor=[1.0, 0.5, 0.25],
            extensions={"KHR_materials_emissive_strength": {"emissiveStrength": 2.5}},
        ),
    ]
    cube_m = (
        np.array(trimesh.transformations.translation_matrix([0, 0.4, 0]))
        @ np.array(trimesh.transformations.rotation_matrix(math.radians(30), [0, 1, 0]))
        @ np.diag([0.8, 0.8, 0.8, 1.0])
    )
    nodes = [
        g.Node(name="floor", mesh=0),
        g.Node(
            name="group",
            translation=[0.3, 0.0, -0.2],
            rotation=quat_axis([0, 1, 0], 10),
            scale=[1.2, 1.2, 1.2],
            children=[2],
        ),
        g.Node(name="cube", mesh=1, matrix=[float(x) for x in cube_m.T.flatten()]),
        g.Node(name="strip", mesh=2),
        g.Node(name="fan", mesh=3, translation=[1.0, 1.8, -1.5]),
        g.Node(name="slab", mesh=4),
        g.Node(name="persp", camera=0, translation=[0.5, 3.0, 6.0], rotation=quat_axis([1, 0, 0], -25)),
        g.Node(name="ortho", camera=1, translation=[0.0, 8.0, 0.0], rotation=quat_axis([1, 0, 0], -90)),
        g.Node(
            name="sun",
            rotation=quat_mul(quat_axis([0, 1, 0], 30), quat_axis([1, 0, 0], -60)),
            extensions={"KHR_lights_punctual": {"light": 0}},
        ),
        g.Node(name="bulb", translation=[1.5, 2.0, 1.0], extensions={"KHR_lights_punctual": {"light": 1}}),
        g.Node(
            name="spot",
            translation=[-1.0, 3.0, 0.5],
            rotation=quat_axis([1, 0, 0], -80),
            extensions={"KHR_lights_punctual": {"light": 2}},
        ),
    ]
    doc = g.GLTF2(
        asset=g.Asset(version="2.0", generator="pygltflib (tests/data/gltf/make.py)"),
        scene=0,
        scenes=[g.Scene(nodes=[0, 1, 3, 4, 5, 6, 7, 8, 9, 10])],
        nodes=nodes,
        meshes=meshes,
        materials=materials,
        cameras=[
            g.Camera(name="persp", type="perspective", perspective=g.Perspective(yfov=0.8, aspectRatio=1.5, znear=0.1, zfar=100)),
            g.Camera(name="ortho", type="orthographic", orthographic=g.Orthographic(xmag=3.0, ymag=2.5, znear=0.1, zfar=100)),
        ],
        extensionsUsed=[
            "KHR_lights_punctual",
            "KHR_materials_specular",
            "KHR_materials_pbrSpecularGlossiness",
            "KHR_materials_unlit",
            "KHR_materials_emissive_strength",
        ],
        extensions={
            "KHR_lights_punctual": {
                "lights": [
                    {"name": "sun", "type": "directional", "color": [1.0, 0.9, 0.8], "intensity": 3.0},
                    {"name": "bulb", "type": "point", "color": [0.5, 0.7, 1.0], "intensity": 20.0, "range": 6.0},
                    {
                        "name": "spot",
                        "type": "spot",
                        "color": [1.0, 1.0, 1.0],
                        "intensity": 40.0,
                        "spot": {"innerConeAngle": 0.2, "outerConeAngle": 0.5},
                    },
                ]
            }
        },
        accessors=b.accessors,
        bufferViews=b.views,
        buffers=[g.Buffer(byteLength=len(b.data))],
    )
    doc.set_binary_blob(bytes(b.data))
    doc.save_binary(f"{HERE}/scene.glb")
    doc.convert_buffers(g.BufferFormat.DATAURI)
    doc.save_json(f"{HERE}/scene.gltf")


def sparse_pair():
    grid = [[x - 1.5, 0.0, z - 1.5] for z in range(4) for x in range(4)]
    lifted = {5: 0.6, 6: 0.9, 9: 0.4, 10: 0.7}  # vertex -> its height
    tri = [[-1.0, 0.2, 1.8], [1.0, 0.2, 1.8], [0.0, 1.4, 1.6]]
    grid_ix = []
    for z in range(3):
        for x in range(3):
            a = 4 * z + x
            grid_ix += [a, a + 4, a + 1, a + 1, a + 4, a + 5]
    dense_grid = [[p[0], lifted.get(i, p[1]), p[2]] for i, p in enumerate(grid)]

    def write(sparse, name):
        b = Blob()
        bounds = lambda pts: ([min(p[i] for p in pts) for i in range(3)], [max(p[i] for p in pts) for i in range(3)])
        if sparse:
            grid_acc = b.positions(grid)
            b.accessors[grid_acc].min, b.accessors[grid_acc].max = bounds(dense_grid)
            keys = sorted(lifted)
            ix = b.add("B", keys, g.UNSIGNED_BYTE, g.SCALAR, len(keys))
            vals = b.add("f", [c for k in keys for c in [grid[k][0], lifted[k], grid[k][2]]], g.FLOAT, g.VEC3, len(keys))
            b.accessors[grid_acc].sparse = g.Sparse(
                count=len(keys),
                indices=g.AccessorSparseIndices(bufferView=b.accessors[ix].bufferView, componentType=g.UNSIGNED_BYTE),
                values=g.AccessorSparseValues(bufferView=b.accessors[vals].bufferView),
            )
            tix = b.add("H", [0, 1, 2], g.UNSIGNED_SHORT, g.SCALAR, 3)
            tvals = b.add("f", [c for p in tri for c in p], g.FLOAT, g.VEC3, 3)
            lo, hi = bounds(tri)
            b.accessors.append(
                g.Accessor(
                    componentType=g.FLOAT,
                    count=3,
                    type=g.VEC3,
                    min=lo,
                    max=hi,
                    sparse=g.Sparse(
                        count=3,
                        indices=g.AccessorSparseIndices(bufferView=b.accessors[tix].bufferView, componentType=g.UNSIGNED_SHORT),
                        values=g.AccessorSparseValues(bufferView=b.accessors[tvals].bufferView),
                    ),
                )
            )
            tri_acc = len(b.accessors) - 1
        else:
            grid_acc = b.positions(dense_grid)
            tri_acc = b.positions(tri)
        gi = b.indices(grid_ix, "H", g.UNSIGNED_SHORT)
        ti = b.indices([0, 1, 2], "H", g.UNSIGNED_SHORT)
        meshes = [
            g.Mesh(name="ridge", primitives=[g.Primitive(attributes=g.Attributes(POSITION=grid_acc), indices=gi)]),
            g.Mesh(name="sail", primitives=[g.Primitive(attributes=g.Attributes(POSITION=tri_acc), indices=ti)]),
        ]
        nodes = [
            g.Node(name="ridge", mesh=0),
            g.Node(name="sail", mesh=1),
            g.Node(name="persp", camera=0, translation=[0.0, 2.3, 3.4], rotation=quat_axis([1, 0, 0], -36)),
        ]
        doc = g.GLTF2(
            asset=g.Asset(version="2.0", generator="pygltflib (tests/data/gltf/make.py)"),
            scene=0,
            scenes=[g.Scene(nodes=list(range(len(nodes))))],
            nodes=nodes,
            meshes=meshes,
            cameras=[g.Camera(type="perspective", perspective=g.Perspective(yfov=0.8, aspectRatio=1.5, znear=0.1))],
            accessors=b.accessors,
            bufferViews=b.views,
            buffers=[g.Buffer(byteLength=len(b.data))],
        )
        doc.set_binary_blob(bytes(b.data))
        doc.convert_buffers(g.BufferFormat.DATAURI)
        doc.save_json(f"{HERE}/{name}")

    write(True, "sparse.gltf")
    write(False, "sparse_dense.gltf")


def trimesh_scene():
    s = trimesh.Scene()
    ico = trimesh.creation.icosphere(subdivisions=2, radius=0.7)
    box = trimesh.creation.box(extents=[1.0, 0.5, 2.0])
    s.add_geometry(ico, node_name="ico", geom_name="ico", transform=trimesh.transformations.translation_matrix([-0.8, 0.2, 0]))
    t = trimesh.transformations.rotation_matrix(math.radians(35), [0.3, 1, 0.2]) @ np.diag([1.0, 1.5, 0.8, 1.0])
    t[:3, 3] = [0.9, 0.0, -0.3]
    s.add_geometry(box, node_name="box", geom_name="box", transform=t)
    s.export(f"{HERE}/trimesh_scene.glb")


if __name__ == "__main__":
    scene()
    sparse_pair()
    trimesh_scene()
