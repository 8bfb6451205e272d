"""phongrt from Python: render a scene into numpy arrays, keep a scene loaded between renders,
explain a pixel, and run batches on another engine (see docs/python.md).

    >>> import phongrt
    >>> img = phongrt.render("scenes/spot_30.toml", size=(64, 48))
    >>> img.rgb.shape
    (48, 64, 3)

The renderer is phongrt's Rust library (the same code as the ``phongrt`` command): the images are the
command's bit for bit, and ``Image.write_exr`` writes the file ``phongrt render`` would.
"""

import errno
import json
import os
import warnings

import numpy as np

from . import _phongrt
from ._phongrt import SceneError, __version__, read_exr as _read_exr

__all__ = ["render", "Scene", "Image", "SceneError", "PhongrtWarning", "read_exr", "__version__"]


class PhongrtWarning(UserWarning):
    """A legal but suspicious scene (no lights, a layer that can only be 0), as the command warns."""


def _toml(value):
    """A Python value as TOML text for an override."""
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, (int, float, np.integer, np.floating)):
        return repr(float(value)) if isinstance(value, (float, np.floating)) else str(int(value))
    if isinstance(value, str):
        return json.dumps(value)
    if isinstance(value, (list, tuple, np.ndarray)):
        return "[" + ", ".join(_toml(v) for v in value) + "]"
    raise TypeError(f"cannot write {value!r} as a TOML value")


def _set_list(set):
    """Overrides as ``KEY=VALUE`` strings: a dict {key: value}, one string or a list of strings."""
    if set is None:
        return []
    if isinstance(set, str):
        return [set]
    if isinstance(set, dict):
        return [f"{k}={_toml(v)}" for k, v in set.items()]
    return [str(s) for s in set]


def _size(size):
    if size is None:
        return None
    w, h = size
    return (int(w), int(h))


def _source(source):
    """(path, text): a scene file's path, or TOML text (which has a newline) named `<string>`."""
    if isinstance(source, (bytes, bytearray)):
        source = source.decode("utf-8")
    if isinstance(source, str) and "\n" in source:
        return "<string>", source
    path = os.fspath(source)
    if not os.path.exists(path):
        raise FileNotFoundError(errno.ENOENT, os.strerror(errno.ENOENT), path)
    return path, None


class Image:
    """A rendered image.

    ``rgba``: H×W×4 float32 (row 0 at the top; A = fraction of samples that hit a surface), owning
    the renderer's buffer; ``rgb`` and ``alpha`` are views of it. ``layers``: name → array for the
    layers asked for (``depth`` H×W, ``normal`` H×W×3, ``light0.shadow`` H×W uint8, ``light0.occluder``
    and ``object`` H×W int32, ``diffuse`` H×W×3, ...), views of one H×W×C float32 buffer
    (``layer_data``, channels ``channels``) except the shadow classes and object ids, converted to
    integers. ``stats``: rays,
    times, size. ``write_exr(path)`` writes the EXR ``phongrt render`` writes for the same scene and
    options.
    """

    def __init__(self, parts):
        rgba, layer_data, groups, names, stats, header, notes, camera = parts
        self.rgba = rgba
        self.rgb = rgba[:, :, :3]
        self.alpha = rgba[:, :, 3]
        self.layer_data = layer_data
        self.channels = list(names)
        self.stats = stats
        self.header = dict(header)
        self._header = list(header)
        self._camera = camera
        self.warnings = list(notes)
        self.layers = {}
        for name, first, count in groups:
            if count == 1:
                a = layer_data[:, :, first]
                if name.endswith(".shadow"):
                    a = a.astype(np.uint8)
                elif name.endswith(".occluder") or name == "object":
                    a = a.astype(np.int32)
            else:
                a = layer_data[:, :, first:first + count]
            self.layers[name] = a

    @property
    def shape(self):
        """(height, width)."""
        return self.rgba.shape[:2]

    def write_exr(self, path):
        """Writes the float32 EXR (R, G, B, A and the layers' channels, the command's header),
        staged to a temporary file and renamed into place."""
        _phongrt.write_exr(os.fspath(path), self.rgba, self.layer_data, self.channels, self._header, self._camera)

    def __repr__(self):
        h, w = self.shape
        return f"<phongrt.Image {w}x{h}, {self.stats['samples']} spp, layers {list(self.layers)}>"


class Scene:
    """A scene description loaded and compiled once (meshes read, BVHs built).

    ``source`` is a scene file's path or TOML text (relative paths in text are relative to the
    working folder); ``set`` overrides keys as ``phongrt render --set`` does (a dict
    ``{"camera.fov_y": 20}`` or strings ``"camera.fov_y=20"``). ``render`` and ``explain`` take further
    overrides per call; while they leave the objects unchanged (camera, lights, materials' values,
    lighting, fog, ``[image]``), the scene's BVHs are reused and no mesh is read again.
    """

    def __init__(self, source, set=None, *, size=None, samples=None):
        path, text = _source(source)
        self._scene = _phongrt._Scene(path, text, _size(size), samples, _set_list(set))

    def render(self, *, samples=None, size=None, set=None, aovs=(), threads=None):
        """Renders with these overrides added; returns an :class:`Image`.

        ``aovs``: layer names as ``--aov`` takes them (``"depth"``, ``"normal"``, ``"light0.shadow"``,
        ...). ``threads``: worker threads (default all cores); the image is the same for any count.
        The GIL is released while rendering; Ctrl-C stops the render with KeyboardInterrupt.
        """
        if isinstance(aovs, str):
            aovs = [aovs]
        parts = self._scene.render(_size(size), samples, _set_list(set), list(aovs), threads)
        img = Image(parts)
        for w in img.warnings:
            warnings.warn(f"{self._scene.path}: {w}", PhongrtWarning, stacklevel=2)
        return img

    def explain(self, x, y, *, size=None, set=None):
        """``phongrt explain --pixel X,Y --json`` as a dict (one ray through the pixel's centre)."""
        return json.loads(self._scene.explain(int(x), int(y), _size(size), _set_list(set)))

    @property
    def path(self):
        return self._scene.path

    @property
    def size(self):
        """(width, height) of the compiled description."""
        w, h, _ = self._scene.image
        return (w, h)

    @property
    def samples(self):
        return self._scene.image[2]

    @property
    def lights(self):
        """How many lights."""
        return self._scene.lights

    @property
    def triangles(self):
        return self._scene.triangles

    @property
    def load_time(self):
        """Seconds reading and compiling took (without the BVH build)."""
        return self._scene.load_time

    @property
    def build_time(self):
        """Seconds the BVH build took."""
        return self._scene.build_time


def render(scene, *, samples=None, size=None, set=None, aovs=(), threads=None):
    """Renders ``scene`` (a path, TOML text or a :class:`Scene`) with these overrides; see
    :meth:`Scene.render`. ``phongrt.render(path, size=(64, 48), set=...)`` gives the pixels, layers and
    EXR of ``phongrt render path --size 64x48 --set ...``."""
    if isinstance(scene, Scene):
        return scene.render(samples=samples, size=size, set=set, aovs=aovs, threads=threads)
    s = Scene(scene, set=set, size=size, samples=samples)
    return s.render(aovs=aovs, threads=threads)


def read_exr(path):
    """An EXR's channels (name → H×W float32 array) and header strings (a dict), read with
    phongrt's own reader."""
    channels, attributes = _read_exr(os.fspath(path))
    return channels, dict(attributes)
