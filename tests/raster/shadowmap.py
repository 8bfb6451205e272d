#!/usr/bin/env python3
"""A real rasterizer with shadow maps, for tests/compare.rs: renders a phongrt scene (planes, spheres,
point lights, perspective camera) with OpenGL on Mesa's software driver (OSMesa, llvmpipe), the
Phong equation per fragment in GLSL, and one depth map per light, then writes a float32 EXR.

    shadowmap.py SCENE.toml OUT.exr --size WxH [--bias B] [--slope S] [--map N]

The shadow test of a fragment: its distance to the light minus (B + S * tan(angle of incidence))
against the distance stored in the light's map (nearest texel, no filtering). B = 0 gives acne; a
large B loses the shadow where an occluder touches the receiver (peter-panning). Each pixel is the
mean of 2x2 samples (rendered at twice the size), like phongrt's 4 stratified samples.

Needs PyOpenGL, numpy and libosmesa6 (PYOPENGL_PLATFORM=osmesa is set here).
"""
import argparse
import math
import os
import struct
import sys
import tomllib

os.environ.setdefault("PYOPENGL_PLATFORM", "osmesa")

import numpy as np  # noqa: E402
from OpenGL import GL, arrays  # noqa: E402
from OpenGL.osmesa import (  # noqa: E402
    OSMESA_CONTEXT_MAJOR_VERSION, OSMESA_CONTEXT_MINOR_VERSION, OSMESA_CORE_PROFILE,
    OSMESA_DEPTH_BITS, OSMESA_FORMAT, OSMESA_PROFILE, OSMESA_RGBA, OSMesaCreateContextAttribs,
    OSMesaMakeCurrent)


def normalize(v):
    v = np.asarray(v, dtype=np.float64)
    return v / np.linalg.norm(v)


def look_at(eye, target, up):
    f = normalize(np.subtract(target, eye))
    if abs(np.dot(f, normalize(up))) > 0.999:
        up = [1.0, 0.0, 0.0]
    r = normalize(np.cross(f, up))
    u = np.cross(r, f)
    m = np.identity(4)
    m[0, :3], m[1, :3], m[2, :3] = r, u, -f
    m[:3, 3] = -m[:3, :3] @ np.asarray(eye, dtype=np.float64)
    return m


def perspective(fov_y_deg, aspect, near, far):
    t = 1.0 / math.tan(math.radians(fov_y_deg) / 2.0)
    m = np.zeros((4, 4))
    m[0, 0], m[1, 1] = t / aspect, t
    m[2, 2], m[2, 3] = (far + near) / (near - far), 2.0 * far * near / (near - far)
    m[3, 2] = -1.0
    return m


def sphere_mesh(center, radius, rings=64, segments=128):
    verts = []
    for i in range(rings + 1):
        th = math.pi * i / rings
        for j in range(segments + 1):
            ph = 2.0 * math.pi * j / segments
            n = (math.sin(th) * math.cos(ph), math.cos(th), math.sin(th) * math.sin(ph))
            verts.append([center[k] + radius * n[k] for k in range(3)] + list(n))
    idx = []
    for i in range(rings):
        for j in range(segments):
            a, b = i * (segments + 1) + j, (i + 1) * (segments + 1) + j
            idx += [a, b, a + 1, a + 1, b, b + 1]
    return np.array(verts, np.float32), np.array(idx, np.uint32)


def plane_mesh(point, normal, half=400.0):
    n = normalize(normal)
    t = normalize(np.cross(n, [1.0, 0.0, 0.0] if abs(n[0]) < 0.9 else [0.0, 0.0, 1.0]))
    b = np.cross(n, t)
    p = np.asarray(point, dtype=np.float64)
    corners = [p + half * (sx * t + sy * b) for sx, sy in ((-1, -1), (1, -1), (1, 1), (-1, 1))]
    verts = [list(c) + list(n) for c in corners]
    return np.array(verts, np.float32), np.array([0, 1, 2, 0, 2, 3], np.uint32)


VS = """#version 330 core
layout(location = 0) in vec3 pos;
layout(location = 1) in vec3 nrm;
uniform mat4 mvp;
out vec3 wpos;
out vec3 wnrm;
void main() { wpos = pos; wnrm = nrm; gl_Position = mvp * vec4(pos, 1.0); }
"""

DEPTH_FS = """#version 330 core
in vec3 wpos;
in vec3 wnrm;
uniform vec3 light_pos;
out vec4 colour;
void main() { colour = vec4(distance(wpos, light_pos), 0.0, 0.0, 1.0); }
"""

SHADE_FS = """#version 400 core
#define MAX_LIGHTS 4
in vec3 wpos;
in vec3 wnrm;
uniform vec3 eye;
uniform vec3 global_ambient;
uniform vec3 ke, ka, kd, ks;
uniform float shininess;
uniform int lights;
uniform vec3 lpos[MAX_LIGHTS];
uniform vec3 la[MAX_LIGHTS], ld[MAX_LIGHTS], ls[MAX_LIGHTS];
uniform vec3 latt[MAX_LIGHTS];
uniform int lshadows[MAX_LIGHTS];
uniform mat4 lmvp[MAX_LIGHTS];
uniform sampler2D lmap[MAX_LIGHTS];
uniform float bias, slope;
out vec4 colour;
void main() {
    vec3 n = normalize(wnrm);
    vec3 v = normalize(eye - wpos);
    if (dot(n, v) < 0.0) n = -n;   // two-sided lighting
    vec3 c = ke + ka * global_ambient;
    for (int i = 0; i < lights; ++i) {
        vec3 lv = lpos[i] - wpos;
        float d = length(lv);
        vec3 l = lv / d;
        float att = 1.0 / (latt[i].x + latt[i].y * d + latt[i].z * d * d);
        c += att * ka * la[i];
        float ndl = dot(n, l);
        if (ndl <= 0.0) continue;
        float vis = 1.0;
        if (lshadows[i] != 0) {
            vec4 q = lmvp[i] * vec4(wpos, 1.0);
            vec3 s = q.xyz / q.w * 0.5 + 0.5;
            if (q.w > 0.0 && all(greaterThanEqual(s.xy, vec2(0.0))) && all(lessThanEqual(s.xy, vec2(1.0)))) {
                float stored = texture(lmap[i], s.xy).r;
                float tan_i = sqrt(max(1.0 - ndl * ndl, 0.0)) / ndl;
                if (d - (bias + slope * min(tan_i, 10.0)) > stored) vis = 0.0;
            }
        }
        vec3 h = normalize(l + v);
        float spec = pow(max(dot(n, h), 0.0), shininess);
        c += att * vis * (kd * ld[i] * ndl + ks * ls[i] * spec);
    }
    colour = vec4(c, 1.0);
}
"""


def program(vs, fs):
    p = GL.glCreateProgram()
    for src, kind in ((vs, GL.GL_VERTEX_SHADER), (fs, GL.GL_FRAGMENT_SHADER)):
        s = GL.glCreateShader(kind)
        GL.glShaderSource(s, src)
        GL.glCompileShader(s)
        if not GL.glGetShaderiv(s, GL.GL_COMPILE_STATUS):
            sys.exit("shader: " + GL.glGetShaderInfoLog(s).decode())
        GL.glAttachShader(p, s)
    GL.glLinkProgram(p)
    if not GL.glGetProgramiv(p, GL.GL_LINK_STATUS):
        sys.exit("link: " + GL.glGetProgramInfoLog(p).decode())
    return p


def float_target(w, h):
    tex = GL.glGenTextures(1)
    GL.glBindTexture(GL.GL_TEXTURE_2D, tex)
    GL.glTexImage2D(GL.GL_TEXTURE_2D, 0, GL.GL_RGBA32F, w, h, 0, GL.GL_RGBA, GL.GL_FLOAT, None)
    for k in (GL.GL_TEXTURE_MIN_FILTER, GL.GL_TEXTURE_MAG_FILTER):
        GL.glTexParameteri(GL.GL_TEXTURE_2D, k, GL.GL_NEAREST)
    for k in (GL.GL_TEXTURE_WRAP_S, GL.GL_TEXTURE_WRAP_T):
        GL.glTexParameteri(GL.GL_TEXTURE_2D, k, GL.GL_CLAMP_TO_EDGE)
    depth = GL.glGenRenderbuffers(1)
    GL.glBindRenderbuffer(GL.GL_RENDERBUFFER, depth)
    GL.glRenderbufferStorage(GL.GL_RENDERBUFFER, GL.GL_DEPTH_COMPONENT32F, w, h)
    fbo = GL.glGenFramebuffers(1)
    GL.glBindFramebuffer(GL.GL_FRAMEBUFFER, fbo)
    GL.glFramebufferTexture2D(GL.GL_FRAMEBUFFER, GL.GL_COLOR_ATTACHMENT0, GL.GL_TEXTURE_2D, tex, 0)
    GL.glFramebufferRenderbuffer(GL.GL_FRAMEBUFFER, GL.GL_DEPTH_ATTACHMENT, GL.GL_RENDERBUFFER, depth)
    assert GL.glCheckFramebufferStatus(GL.GL_FRAMEBUFFER) == GL.GL_FRAMEBUFFER_COMPLETE
    return fbo, tex


def write_exr(path, rgb):
    """A single-part, uncompressed, scanline float32 EXR with channels B, G, R."""
    h, w, _ = rgb.shape

    def attr(name, kind, data):
        return name.encode() + b"\0" + kind.encode() + b"\0" + struct.pack("<i", len(data)) + data

    chlist = b"".join(c.encode() + b"\0" + struct.pack("<iBBBBii", 2, 0, 0, 0, 0, 1, 1) for c in "BGR") + b"\0"
    box = struct.pack("<iiii", 0, 0, w - 1, h - 1)
    header = (b"\x76\x2f\x31\x01" + struct.pack("<i", 2)
              + attr("channels", "chlist", chlist) + attr("compression", "compression", b"\0")
              + attr("dataWindow", "box2i", box) + attr("displayWindow", "box2i", box)
              + attr("lineOrder", "lineOrder", b"\0") + attr("pixelAspectRatio", "float", struct.pack("<f", 1.0))
              + attr("screenWindowCenter", "v2f", struct.pack("<ff", 0.0, 0.0))
              + attr("screenWindowWidth", "float", struct.pack("<f", 1.0)) + b"\0")
    line_bytes = 3 * w * 4
    start = len(header) + 8 * h
    offsets = b"".join(struct.pack("<Q", start + y * (8 + line_bytes)) for y in range(h))
    blocks = []
    for y in range(h):
        data = b"".join(np.ascontiguousarray(rgb[y, :, c], dtype="<f4").tobytes() for c in (2, 1, 0))
        blocks.append(struct.pack("<ii", y, len(data)) + data)
    tmp = path + ".tmp"
    with open(tmp, "wb") as f:
        f.write(header + offsets + b"".join(blocks))
    os.replace(tmp, path)


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("scene")
    ap.add_argument("out")
    ap.add_argument("--size", required=True)
    ap.add_argument("--bias", type=float, default=0.01)
    ap.add_argument("--slope", type=float, default=0.0)
    ap.add_argument("--map", type=int, default=2048)
    a = ap.parse_args()
    w, h = (int(x) for x in a.size.lower().split("x"))
    with open(a.scene, "rb") as f:
        sc = tomllib.load(f)

    cam = sc["camera"]
    lighting = sc.get("lighting", {})
    if lighting.get("specular_model", "blinn") != "blinn" or not lighting.get("local_viewer", True):
        sys.exit("shadowmap.py: only Blinn specular with a local viewer")
    materials = {m["name"]: m for m in sc.get("material", [])}
    lights = sc.get("light", [])
    if len(lights) > 4 or any(l["kind"] != "point" for l in lights):
        sys.exit("shadowmap.py: up to 4 point lights only")

    ss = 2  # 2x2 samples per pixel
    W, H = w * ss, h * ss
    attrs = arrays.GLintArray.asArray([OSMESA_FORMAT, OSMESA_RGBA, OSMESA_DEPTH_BITS, 24,
                                       OSMESA_PROFILE, OSMESA_CORE_PROFILE,
                                       OSMESA_CONTEXT_MAJOR_VERSION, 4, OSMESA_CONTEXT_MINOR_VERSION, 0, 0])
    ctx = OSMesaCreateContextAttribs(attrs, None)
    buf = arrays.GLubyteArray.zeros((H, W, 4))
    if not ctx or not OSMesaMakeCurrent(ctx, buf, GL.GL_UNSIGNED_BYTE, W, H):
        sys.exit("shadowmap.py: no OSMesa context")

    # Geometry: one VAO per object, with its material.
    objects = []
    for o in sc.get("object", []):
        if o["kind"] == "sphere":
            v, i = sphere_mesh(o["center"], o["radius"])
        elif o["kind"] == "plane":
            v, i = plane_mesh(o["point"], o["normal"])
        else:
            sys.exit(f"shadowmap.py: object kind {o['kind']} not supported")
        vao = GL.glGenVertexArrays(1)
        GL.glBindVertexArray(vao)
        vbo, ebo = GL.glGenBuffers(2)
        GL.glBindBuffer(GL.GL_ARRAY_BUFFER, vbo)
        GL.glBufferData(GL.GL_ARRAY_BUFFER, v.nbytes, v, GL.GL_STATIC_DRAW)
        GL.glBindBuffer(GL.GL_ELEMENT_ARRAY_BUFFER, ebo)
        GL.glBufferData(GL.GL_ELEMENT_ARRAY_BUFFER, i.nbytes, i, GL.GL_STATIC_DRAW)
        for loc in (0, 1):
            GL.glEnableVertexAttribArray(loc)
            GL.glVertexAttribPointer(loc, 3, GL.GL_FLOAT, False, 24, GL.GLvoidp(12 * loc))
        m = materials.get(o.get("material"), {})
        objects.append((vao, len(i), m))

    def draw(prog, with_material):
        for vao, count, m in objects:
            if with_material:
                for key, default in (("emission", [0, 0, 0]), ("ambient", [0.2] * 3),
                                     ("diffuse", [0.8] * 3), ("specular", [0, 0, 0])):
                    name = {"emission": "ke", "ambient": "ka", "diffuse": "kd", "specular": "ks"}[key]
                    GL.glUniform3f(GL.glGetUniformLocation(prog, name), *m.get(key, default))
                GL.glUniform1f(GL.glGetUniformLocation(prog, "shininess"), m.get("shininess", 0.0))
            GL.glBindVertexArray(vao)
            GL.glDrawElements(GL.GL_TRIANGLES, count, GL.GL_UNSIGNED_INT, None)

    GL.glEnable(GL.GL_DEPTH_TEST)
    # 1. One distance map per light: a 150-degree frustum looking down from the light.
    depth_prog = program(VS, DEPTH_FS)
    maps = []
    for l in lights:
        fbo, tex = float_target(a.map, a.map)
        lp = np.asarray(l["position"], dtype=np.float64)
        view = look_at(lp, lp + np.array([0.0, -1.0, 0.0]), [0.0, 0.0, -1.0])
        mvp = perspective(150.0, 1.0, 0.05, 500.0) @ view
        GL.glViewport(0, 0, a.map, a.map)
        GL.glClearColor(1e30, 0, 0, 1)
        GL.glClear(GL.GL_COLOR_BUFFER_BIT | GL.GL_DEPTH_BUFFER_BIT)
        GL.glUseProgram(depth_prog)
        GL.glUniformMatrix4fv(GL.glGetUniformLocation(depth_prog, "mvp"), 1, True, mvp.astype(np.float32))
        GL.glUniform3f(GL.glGetUniformLocation(depth_prog, "light_pos"), *lp)
        draw(depth_prog, False)
        maps.append((tex, mvp))

    # 2. The camera pass.
    fbo, _ = float_target(W, H)
    eye = np.asarray(cam["eye"], dtype=np.float64)
    view = look_at(eye, cam["look_at"], cam.get("up", [0.0, 1.0, 0.0]))
    mvp = perspective(cam["fov_y"], W / H, 0.05, 1000.0) @ view
    bg = sc["image"].get("background", [0.0, 0.0, 0.0])
    GL.glViewport(0, 0, W, H)
    GL.glClearColor(bg[0], bg[1], bg[2], 1)
    GL.glClear(GL.GL_COLOR_BUFFER_BIT | GL.GL_DEPTH_BUFFER_BIT)
    prog = program(VS, SHADE_FS)
    GL.glUseProgram(prog)
    u = lambda name: GL.glGetUniformLocation(prog, name)  # noqa: E731
    GL.glUniformMatrix4fv(u("mvp"), 1, True, mvp.astype(np.float32))
    GL.glUniform3f(u("eye"), *eye)
    GL.glUniform3f(u("global_ambient"), *lighting.get("global_ambient", [0.2, 0.2, 0.2]))
    GL.glUniform1i(u("lights"), len(lights))
    GL.glUniform1f(u("bias"), a.bias)
    GL.glUniform1f(u("slope"), a.slope)
    for i, l in enumerate(lights):
        GL.glUniform3f(u(f"lpos[{i}]"), *l["position"])
        GL.glUniform3f(u(f"la[{i}]"), *l.get("ambient", [0, 0, 0]))
        GL.glUniform3f(u(f"ld[{i}]"), *l.get("diffuse", [1, 1, 1]))
        GL.glUniform3f(u(f"ls[{i}]"), *l.get("specular", [1, 1, 1]))
        GL.glUniform3f(u(f"latt[{i}]"), *l.get("attenuation", [1, 0, 0]))
        GL.glUniform1i(u(f"lshadows[{i}]"), int(l.get("shadows", True)))
        GL.glUniformMatrix4fv(u(f"lmvp[{i}]"), 1, True, maps[i][1].astype(np.float32))
        GL.glActiveTexture(GL.GL_TEXTURE0 + i)
        GL.glBindTexture(GL.GL_TEXTURE_2D, maps[i][0])
        GL.glUniform1i(u(f"lmap[{i}]"), i)
    draw(prog, True)
    GL.glFinish()
    px = GL.glReadPixels(0, 0, W, H, GL.GL_RGBA, GL.GL_FLOAT)
    img = np.frombuffer(px, dtype=np.float32).reshape(H, W, 4)[::-1, :, :3].astype(np.float64)
    img = img.reshape(h, ss, w, ss, 3).mean(axis=(1, 3))
    write_exr(a.out, img.astype(np.float32))


if __name__ == "__main__":
    main()
