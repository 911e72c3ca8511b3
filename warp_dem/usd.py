"""USD output: a DEM run as an animated ``UsdGeom.PointInstancer``, streamed as value clips.

Units are SI (metres, seconds); time code = frame index. The animation is written as USD value
clips: every save writes the frames since the last one, once, to a new clip layer
``<name>.clips/NNNNNN.usdc`` beside the target, then rewrites the small root layer (the prototypes,
the walls' geometry and the list of clips, ``Usd.ClipsAPI``) that names it. So memory holds at most one
block of frames (``save_every``, fewer for large frames: ``BLOCK_BYTES``), and the write cost of a frame
is proportional to the particles, not to frames x particles. Every file is written to a temporary
beside it and atomically renamed, and a clip is on disk before the root names it: whenever the process
dies, the root is a complete stage playing every frame saved so far. A run killed in the middle of a
save (SIGKILL: no cleanup runs) can leave a temporary; the next writer for the same target removes it
and the previous run's clips. numpy in; no Warp dependency.
"""

import argparse
import glob
import os
import re
import tempfile
from pathlib import Path

import numpy as np
from pxr import Gf, Sdf, Tf, Usd, UsdGeom, Vt

from . import checks

SUFFIXES = (".usdc", ".usda")
PROTOTYPE_NAME = "Sphere"
#: at most this many bytes of frames are held in memory before they are written as a clip
BLOCK_BYTES = 64 * 2**20
_CLIP = re.compile(r"(\d{6}\.usdc|manifest\.usda|\..*\.tmp.*)$")  # the files a writer leaves in its clip folder
MARKER_CENTER, MARKER_RADIUS = (0.85, 0.0, 0.0), 0.3
_REACH = MARKER_CENTER[0] + MARKER_RADIUS  # prototype bounding radius (marker pokes out)


# Output paths, checked before a run starts (here, for UsdWriter, record and the command line alike),
# so that a bad path fails in a second rather than after the simulation.

def _as_path(name, value) -> Path:
    if not isinstance(value, (str, os.PathLike)):
        raise TypeError(f"{name}={value!r} must be a file path (str or os.PathLike), not {type(value).__name__}")
    return Path(value)


def _probe_writable(name, value, directory: Path) -> None:
    """Create and delete a file in ``directory``: permission bits alone would say yes to root, and
    nothing but trying tells a read-only mount or a pseudo-filesystem such as /proc."""
    try:
        fd, probe = tempfile.mkstemp(dir=directory, prefix=".warp-dem-write-test-")
    except OSError as e:
        raise PermissionError(f"{name}={os.fspath(value)!r}: cannot create files in directory "
                              f"{os.fspath(directory)!r} ({e.strerror or e})") from None
    os.close(fd)
    os.unlink(probe)


def _check_parent(name, value, p: Path) -> None:
    parent = p.absolute().parent
    if not parent.exists():
        raise FileNotFoundError(f"{name}={os.fspath(value)!r}: directory {os.fspath(parent)!r} does not exist")
    if not parent.is_dir():
        raise NotADirectoryError(f"{name}={os.fspath(value)!r}: {os.fspath(parent)!r} is not a directory")
    _probe_writable(name, value, parent)


def writable_file(name, value, suffixes=None) -> Path:
    """``value`` as a Path that a file can be written to: ending in one of ``suffixes`` (if given), not a
    directory, in an existing, writable directory. TypeError for a non-path, ValueError for a wrong
    suffix, OSError (FileNotFoundError, NotADirectoryError, ...) for the file system saying no."""
    p = _as_path(name, value)
    if suffixes and p.suffix not in suffixes:
        raise ValueError(f"{name}={os.fspath(value)!r} must end in {' or '.join(suffixes)}")
    if p.is_dir():
        raise IsADirectoryError(f"{name}={os.fspath(value)!r} is a directory; allowed: a file name"
                                + (f" ending in {' or '.join(suffixes)}" if suffixes else ""))
    _check_parent(name, value, p)
    return p


def writable_dir(name, value) -> Path:
    """``value`` as a Path of a writable directory: one that exists, or one that can be made in an existing,
    writable parent (one level only: a typo in a parent should not create a tree)."""
    p = _as_path(name, value)
    if p.exists():
        if not p.is_dir():
            raise NotADirectoryError(f"{name}={os.fspath(value)!r} exists and is not a directory")
        _probe_writable(name, value, p)
    else:
        _check_parent(name, value, p)
    return p


def _pxr_reason(e) -> str:
    """The messages inside a Tf.ErrorException, without the C++ function, file and line around them."""
    text = str(e)
    reasons = re.findall(r" : '(.*)'\s*$", text, flags=re.MULTILINE)
    return "; ".join(reasons) if reasons else " ".join(text.split())


def _fsync_dir(directory: Path) -> None:
    if hasattr(os, "O_DIRECTORY"):  # make a rename durable
        fd = os.open(directory, os.O_RDONLY | os.O_DIRECTORY)
        try:
            os.fsync(fd)
        finally:
            os.close(fd)


def _export(layer, path: Path) -> None:
    """Write ``layer`` to ``path`` atomically: a temporary beside it, flushed, renamed onto it."""
    tmp = path.with_name(f".{path.name}.tmp{path.suffix}")
    try:
        try:
            ok = layer.Export(str(tmp))  # the suffix picks the format
        except Tf.ErrorException as e:
            raise OSError(f"could not write {str(tmp)!r}: {_pxr_reason(e)}") from None
        if not ok:
            raise OSError(f"could not write {str(tmp)!r}")
        with open(tmp, "rb") as f:
            os.fsync(f.fileno())  # data on disk before the rename, or a power cut can leave it empty
        os.replace(tmp, path)  # atomic on POSIX
    finally:
        tmp.unlink(missing_ok=True)
    _fsync_dir(path.parent)


def _define_sphere_prototype(stage, path):
    """Define a unit sphere (radius 1) with a red marker bump, so spin is visible, at ``path``."""
    root = UsdGeom.Xform.Define(stage, path)
    body = UsdGeom.Sphere.Define(stage, root.GetPath().AppendChild("Body"))
    body.CreateRadiusAttr(1.0)
    body.CreateExtentAttr([(-1.0, -1.0, -1.0), (1.0, 1.0, 1.0)])
    body.CreateDisplayColorAttr([(0.6, 0.6, 0.6)])
    marker = UsdGeom.Sphere.Define(stage, root.GetPath().AppendChild("Marker"))
    marker.CreateRadiusAttr(MARKER_RADIUS)
    marker.CreateExtentAttr([(-MARKER_RADIUS,) * 3, (MARKER_RADIUS,) * 3])
    marker.CreateDisplayColorAttr([(0.9, 0.1, 0.1)])
    marker.AddTranslateOp().Set(Gf.Vec3d(*MARKER_CENTER))
    return root


def write_prototype(path):
    """Write the sphere prototype alone as a stage (defaultPrim /Sphere) for viewers."""
    stage = Usd.Stage.CreateInMemory()
    stage.GetRootLayer().documentation = "Generated by: python -m warp_dem.usd --write-prototype PATH"
    _set_stage_units(stage, "Z")
    stage.SetDefaultPrim(_define_sphere_prototype(stage, "/" + PROTOTYPE_NAME).GetPrim())
    if not stage.GetRootLayer().Export(os.fspath(path)):
        raise OSError(f"could not write {os.fspath(path)!r}")


def _set_stage_units(stage, up_axis):
    UsdGeom.SetStageUpAxis(stage, UsdGeom.Tokens.z if up_axis == "Z" else UsdGeom.Tokens.y)
    UsdGeom.SetStageMetersPerUnit(stage, 1.0)


def _check_array(name, a, shape):
    """Return ``a`` as a float array of ``shape``; reject wrong shapes and non-finite values."""
    a = np.asarray(a)
    if a.dtype.kind != "f":  # float32 from a simulation stays float32: no copy of a large frame
        a = a.astype(np.float64)
    if a.shape != shape:
        raise ValueError(f"{name}: expected shape {shape}, got {a.shape}")
    if not np.isfinite(np.add.reduce(a, axis=None)):  # one pass (an overflow only sends it to the exact test)
        bad = ~np.isfinite(a.reshape(shape[0], -1 if shape[0] else 1)).all(axis=1)
        if bad.any():
            raise ValueError(f"{name}: non-finite value at instance {int(np.argmax(bad))}")
    return a


def _check_radii(radii, allow_empty=False):
    radii = checks.real_array("radii", radii)  # rejects bools and strings that asarray would take
    if radii.ndim != 1 or (radii.size == 0 and not allow_empty):
        raise ValueError(f"radii: expected shape (N,) with N >= 1, got {radii.shape}")
    bad = ~(np.isfinite(radii) & (radii > 0))
    if bad.any():
        i = int(np.argmax(bad))
        raise ValueError(f"radii: must be finite and > 0, radii[{i}] = {radii[i]}")
    return radii


def _clip_polygon(poly: np.ndarray, planes) -> np.ndarray:
    """The part of the convex polygon ``poly`` (K,3) in front of every (point, unit normal) of ``planes``
    (Sutherland-Hodgman); a plane parallel to the polygon's own is skipped."""
    n0 = np.cross(poly[1] - poly[0], poly[2] - poly[0])
    for p, n in planes:
        if np.linalg.norm(np.cross(n, n0)) < 1e-9 * np.linalg.norm(n0):
            continue
        d = (poly - p) @ n
        out = []
        for i in range(len(poly)):
            a, b, da, db = poly[i], poly[(i + 1) % len(poly)], d[i], d[(i + 1) % len(poly)]
            if da >= 0:
                out.append(a)
            if (da >= 0) != (db >= 0):
                out.append(a + (b - a) * (da / (da - db)))
        poly = np.array(out).reshape(-1, 3)
        if len(poly) < 3:
            break
    return poly


def _wall_quad(point, normal, center, side):
    """4 corners (m) of a square of ``side`` in the plane, around the projection of ``center``."""
    n = normal / np.linalg.norm(normal)
    c = center - np.dot(center - point, n) * n
    u = np.cross(n, np.eye(3)[np.argmin(np.abs(n))])
    u /= np.linalg.norm(u)
    v = np.cross(n, u)  # u x v = n: counter-clockwise seen from +n, so the face normal is n
    h = 0.5 * side
    return np.array([c - h * u - h * v, c + h * u - h * v, c + h * u + h * v, c - h * u + h * v])


class UsdWriter:
    """Writes a DEM run as a UsdGeom.PointInstancer animation.

    path: ``.usdc`` (binary) or ``.usda`` (text). radii: (N,) m, > 0, for a fixed set of N particles
    with ids 0..N-1; or None for a run whose particles come and go: then each ``write_frame`` gives the
    ids, radii and materials of that frame, authored as time samples of the instancer's ids,
    protoIndices, scales and primvars (per-frame arrays: usdview and every Hydra viewer draw the
    instances of each frame's arrays, so a new particle appears at the frame it entered).
    planes: (point (3,) m, normal (3,)) walls, drawn as square quads of side
    1.2 x the largest extent of ``bounds`` ((min xyz), (max xyz)) m, or 1 m.
    fps: playback frames per second. save_every: frames between saves to disk (each save writes one
    clip; fewer frames when save_every of them would exceed BLOCK_BYTES).
    up_axis: "Z" or "Y", stage metadata only (coordinates are written as given).
    metadata: a dict of run facts (version, dt, precision, scene file, command) for the root layer's
    customLayerData.
    continue_after: a frame index k: continue the animation already in ``path`` (a resumed run): its
    clips holding frames 0..k are kept, and the next frame written is k + 1. The file's clips must end
    at frame k, as they do at a checkpoint the runner took (it saves the USD there).
    """

    def __init__(self, path, radii, planes=(), fps=60.0, save_every=10, bounds=None, up_axis="Z", materials=None,
                 meshes=(), metadata=None, continue_after=None):
        self._path = writable_file("path", path, SUFFIXES)
        self._varying = radii is None
        radii = np.ones(1) if self._varying else _check_radii(radii)
        fps = checks.real("fps", fps, lo=0.0, lo_open=True)
        save_every = checks.integer("save_every", save_every, lo=1)
        checks.choice("up_axis", up_axis, ("Y", "Z"))
        self._n, self._save_every = radii.size, save_every
        self._closed = False
        self._reach = _REACH * radii  # (N,) m, for the instancer's extent
        # One fixed name per target, so that a run killed mid-save (SIGKILL: no finally runs) leaves a
        # temporary that the next writer for the same target recognises and removes.
        self._tmp = self._path.with_name(f".{self._path.name}.tmp{self._path.suffix}")
        self._clips = self._path.with_name(self._path.name + ".clips")  # the clip layers and their manifest
        self._clip_starts, self._clip_attrs = [], set()  # first frame of each clip; attribute paths in clips
        self._block, self._block_bytes = [], 0  # frames not on disk yet: (time code, [(attribute, value)])
        first = 0 if continue_after is None else checks.integer("continue_after", continue_after, 0) + 1
        # a resumed run continues the file's clips; into a file that is not there, it starts at its own frame
        kept = self._clips_until(first - 1) if continue_after is not None and self._path.exists() else []
        self._remove_leftovers(keep={f"{k:06d}.usdc" for k in range(len(kept))} | ({"manifest.usda"} if kept else set()))

        # In memory: the target file is only ever replaced whole (see _save).
        self._stage = stage = Usd.Stage.CreateInMemory()
        _set_stage_units(stage, up_axis)
        stage.SetTimeCodesPerSecond(float(fps))
        stage.SetFramesPerSecond(float(fps))
        stage.SetStartTimeCode(float(first))
        stage.SetEndTimeCode(0.0)  # raised to the last frame at each save
        stage.SetDefaultPrim(UsdGeom.Xform.Define(stage, "/World").GetPrim())
        if metadata:
            stage.GetRootLayer().customLayerData = {str(k): str(v) for k, v in metadata.items()}

        pi = UsdGeom.PointInstancer.Define(stage, "/World/Particles")
        protos = UsdGeom.Scope.Define(stage, "/World/Particles/Prototypes")
        proto = _define_sphere_prototype(stage, protos.GetPath().AppendChild(PROTOTYPE_NAME))
        pi.CreatePrototypesRel().SetTargets([proto.GetPath()])
        # per-instance primvars, so a viewer can colour or filter by them: the radius [m] and the index of
        # the material in the scene's list (0 for all without ``materials``)
        api = UsdGeom.PrimvarsAPI(pi.GetPrim())
        self._who = (pi.CreateIdsAttr(), pi.CreateProtoIndicesAttr(), pi.CreateScalesAttr(),
                     api.CreatePrimvar("radius", Sdf.ValueTypeNames.FloatArray, UsdGeom.Tokens.vertex).GetAttr(),
                     api.CreatePrimvar("materialIndex", Sdf.ValueTypeNames.IntArray, UsdGeom.Tokens.vertex).GetAttr())
        if not self._varying:  # a fixed set of particles: static (default-time) values
            self._set_who(Usd.TimeCode.Default(), np.arange(self._n), radii, materials)
        self._attrs = (pi.CreatePositionsAttr(), pi.CreateOrientationsAttr(),
                       pi.CreateVelocitiesAttr(), pi.CreateAngularVelocitiesAttr(),
                       pi.CreateExtentAttr())
        self._define_walls(planes, bounds)
        self._define_meshes(meshes)
        self._frames = first  # time code = frame index, also in a resumed run
        self._saved_frames = first if continue_after is not None else -1  # a new file is written even empty
        self._written = 0  # frames this writer wrote
        if kept:  # a resumed run: the clips so far, as the file listed them
            manifest = Sdf.Layer.FindOrOpen(str(self._clips / "manifest.usda"))
            manifest.Reload(force=True)
            manifest.Traverse("/", lambda p: self._clip_attrs.add(p) if p.IsPropertyPath() else None)
            self._clip_starts = kept
            self._author_clips()

    def _set_who(self, t, ids, radii, materials):
        n = len(radii)
        mat = np.zeros(n, np.int64) if materials is None or n == 0 else checks.real_array("materials", materials, (n,))
        if (mat < 0).any() or (mat != np.round(mat)).any():
            raise ValueError("materials: expected (N,) indices >= 0 into the scene's materials")
        values = (Vt.Int64Array.FromNumpy(np.asarray(ids, dtype=np.int64)), Vt.IntArray.FromNumpy(np.zeros(n, np.int32)),
                  Vt.Vec3fArray.FromNumpy(np.repeat(radii[:, None], 3, 1).astype(np.float32)),
                  Vt.FloatArray.FromNumpy(radii.astype(np.float32)), Vt.IntArray.FromNumpy(mat.astype(np.int32)))
        if isinstance(t, Usd.TimeCode):  # the default (static) values of a fixed set of particles
            for attr, value in zip(self._who, values):
                attr.Set(value, t)
        return list(zip(self._who, values))

    def _clips_until(self, last: int) -> list:
        """The first frames of the clips in the file ``path`` that hold its frames 0..``last``."""
        layer = Sdf.Layer.FindOrOpen(str(self._path)) if self._path.is_file() else None
        if layer is not None:
            layer.Reload(force=True)
        world = layer.GetPrimAtPath("/World") if layer is not None else None
        info = dict(world.GetInfo("clips").get("default", {})) if world is not None and world.HasInfo("clips") else {}
        starts = sorted(float(a[0]) for a in info.get("active", []))
        ends = [b - 1 for b in starts[1:]] + [float(layer.endTimeCode) if layer is not None else -1.0]
        kept = [a for a, b in zip(starts, ends) if b <= last]
        if not kept or ends[len(kept) - 1] != last:
            have = f"frames 0 to {ends[len(kept) - 1]:g} in whole clips" if kept else "no frames"
            raise ValueError(f"continue_after={last}: {os.fspath(self._path)!r} holds {have}, not frames 0 to {last}; "
                             "write the resumed run to a new file")
        return kept

    def _remove_leftovers(self, keep=frozenset()):
        """Delete the temporaries of an earlier writer for this target that was killed while saving: ours,
        and the one USD's Export writes first (TfSafeOutputFile: our name's stem + '.' + 6 characters)."""
        stale = [self._tmp] + [Path(p) for p in glob.glob(os.path.join(
            glob.escape(str(self._tmp.parent)), glob.escape(self._tmp.stem) + ".??????"))]
        if self._clips.is_dir():  # a previous run's clips: this run replaces them
            stale += [p for p in self._clips.iterdir() if _CLIP.match(p.name) and p.name not in keep]
        for p in stale:
            if p.is_file():
                p.unlink(missing_ok=True)

    def _define_meshes(self, meshes):
        """Mesh walls (vertices (V,3) m, triangles (T,3)) as UsdGeom.Mesh prims; their pose per frame."""
        for k, (v, t) in enumerate(meshes):
            v = np.asarray(v, dtype=np.float32)
            t = np.asarray(t, dtype=np.int32)
            mesh = UsdGeom.Mesh.Define(self._stage, f"/World/Walls/Mesh_{k}")
            mesh.CreatePointsAttr(Vt.Vec3fArray.FromNumpy(v))
            mesh.CreateFaceVertexCountsAttr(Vt.IntArray.FromNumpy(np.full(len(t), 3, np.int32)))
            mesh.CreateFaceVertexIndicesAttr(Vt.IntArray.FromNumpy(t.reshape(-1)))
            mesh.CreateExtentAttr(UsdGeom.Mesh.ComputeExtent(Vt.Vec3fArray.FromNumpy(v)))
            mesh.CreateDoubleSidedAttr(True)
            mesh.CreateDisplayColorAttr([(0.55, 0.55, 0.6)])
            self._walls.append(mesh)

    def _wall_poses(self, poses, enabled) -> list:
        """Each wall's pose (rotation (x, y, z, w), translation [m]) and visibility, as (attribute, value)
        pairs; the root declares the attributes (their values go to the clips)."""
        out = []
        for k, prim in enumerate(self._walls):
            q, tr = poses[k]
            xf = UsdGeom.Xformable(prim)
            ops = xf.GetOrderedXformOps()
            if not ops:
                ops = [xf.AddTranslateOp(UsdGeom.XformOp.PrecisionDouble),
                       xf.AddOrientOp(UsdGeom.XformOp.PrecisionDouble)]
            on = True if enabled is None else bool(enabled[k])
            out += [(ops[0].GetAttr(), Gf.Vec3d(*map(float, tr))),
                    (ops[1].GetAttr(), Gf.Quatd(float(q[3]), Gf.Vec3d(float(q[0]), float(q[1]), float(q[2])))),
                    (prim.CreateVisibilityAttr(), UsdGeom.Tokens.inherited if on else UsdGeom.Tokens.invisible)]
        return out

    def _define_walls(self, planes, bounds):
        self._walls = []  # planes, then meshes: the prims that wall_poses move
        if bounds is None:
            center, side = None, 1.0
        else:
            b = np.asarray(bounds, dtype=np.float64)
            if b.shape != (2, 3) or not np.isfinite(b).all() or (b[1] < b[0]).any():
                raise ValueError(f"bounds: expected ((xmin,ymin,zmin),(xmax,ymax,zmax)), got {bounds}")
            center, side = b.mean(axis=0), 1.2 * float((b[1] - b[0]).max())
        for k, plane in enumerate(planes):
            p, n = (np.asarray(x, dtype=np.float64) for x in plane)
            if p.shape != (3,) or n.shape != (3,) or not (np.isfinite(p).all() and np.isfinite(n).all()):
                raise ValueError(f"planes[{k}]: expected (point (3,), normal (3,)), finite")
            if np.linalg.norm(n) == 0:
                raise ValueError(f"planes[{k}]: normal is zero")
            quad = _wall_quad(p, n, p if center is None else center, side)
            # cut to the region in front of every other plane: a box's walls are drawn as the box's faces
            others = [(np.asarray(q, dtype=np.float64), np.asarray(m, dtype=np.float64) / np.linalg.norm(m))
                      for j, (q, m) in enumerate(planes) if j != k]
            cut = _clip_polygon(quad, others)
            pts = (cut if len(cut) >= 3 else quad).astype(np.float32)
            mesh = UsdGeom.Mesh.Define(self._stage, f"/World/Walls/Wall_{k}")
            mesh.CreatePointsAttr(Vt.Vec3fArray.FromNumpy(pts))
            mesh.CreateFaceVertexCountsAttr([len(pts)])
            mesh.CreateFaceVertexIndicesAttr(list(range(len(pts))))
            mesh.CreateExtentAttr(UsdGeom.Mesh.ComputeExtent(Vt.Vec3fArray.FromNumpy(pts)))
            mesh.CreateDoubleSidedAttr(True)
            mesh.CreateDisplayColorAttr([(0.5, 0.6, 0.8)])
            self._walls.append(mesh)

    @property
    def frames(self):
        """Number of frames written so far."""
        return self._frames

    def write_frame(self, positions, orientations, velocities, angular_velocities, ids=None, radii=None,
                    materials=None, wall_poses=None, walls_enabled=None):
        """Author one frame and return its index (= time code).

        positions (N,3) m; orientations (N,4) quaternions (x, y, z, w) as wp.quat;
        velocities (N,3) m/s; angular_velocities (N,3) rad/s (stored in deg/s per the schema). For a
        writer made with radii=None: the frame's ``ids`` (N,), ``radii`` (N,) m and ``materials`` (N,)
        too (N may change from frame to frame, and may be 0). ``wall_poses``: for moving walls, each
        wall's (rotation (x, y, z, w), translation (3,) m) at this frame, planes then meshes, with
        ``walls_enabled`` (switched-off walls are invisible at that frame).
        """
        if self._closed:
            raise RuntimeError("write_frame: writer is closed")
        if self._varying != (ids is not None):
            raise ValueError("write_frame: ids, radii and materials are given exactly when the writer was made "
                             "with radii=None")
        if self._varying:
            ids = np.asarray(checks.real_array("ids", ids) if len(ids) else np.zeros(0), dtype=np.int64)
            radii = _check_radii(radii, allow_empty=True) if len(ids) else np.zeros(0)
            if radii.shape != ids.shape:
                raise ValueError(f"radii: expected shape {ids.shape} (one per id), got {radii.shape}")
            self._n, self._reach = len(ids), _REACH * radii
        n = self._n
        x = _check_array("positions", positions, (n, 3))
        q = _check_array("orientations", orientations, (n, 4))
        v = _check_array("velocities", velocities, (n, 3))
        w = _check_array("angular_velocities", angular_velocities, (n, 3))
        t = float(self._frames)
        reach = float(self._reach.max()) if n else 0.0  # the box of the centres grown by the largest reach:
        lo, hi = (x.min(axis=0) - reach, x.max(axis=0) + reach) if n else (np.zeros(3), np.zeros(3))  # bounds all
        # The frame's values, converted (the one copy a frame costs), held until the next save writes
        # them as a clip; a Ctrl-C before the append leaves no half frame.
        values = list(zip(self._attrs, (Vt.Vec3fArray.FromNumpy(x.astype(np.float32)),
                                        Vt.QuathArray.FromNumpy(q.astype(np.float16)),  # same xyzw layout
                                        Vt.Vec3fArray.FromNumpy(v.astype(np.float32)),
                                        Vt.Vec3fArray.FromNumpy(np.degrees(w).astype(np.float32)),
                                        Vt.Vec3fArray.FromNumpy(np.array([lo, hi], np.float32)))))
        if self._varying:
            values += self._set_who(t, ids, radii, materials)
        if wall_poses is not None:
            values += self._wall_poses(wall_poses, walls_enabled)
        self._block.append((t, values))
        self._block_bytes += n * (44 + (32 if self._varying else 0))
        self._frames += 1
        self._written += 1
        full = self._block_bytes * (len(self._block) + 1) / len(self._block) > BLOCK_BYTES
        if self._written == 1 or self._frames % self._save_every == 0 or full:
            self._save()  # the first frame too, so the file exists early
        return self._frames - 1

    def _write_clip(self):
        """The frames held in memory as the next clip layer (and the manifest, when it gains attributes)."""
        k = len(self._clip_starts)
        layer = Sdf.Layer.CreateAnonymous(".usdc")
        clip = Usd.Stage.Open(layer)
        attrs = {}
        for t, values in self._block:
            for attr, value in values:
                a = attrs.get(attr.GetPath())
                if a is None:
                    prim = clip.OverridePrim(attr.GetPrim().GetPath())
                    a = attrs[attr.GetPath()] = prim.CreateAttribute(attr.GetName(), attr.GetTypeName())
                a.Set(value, t)
        self._clips.mkdir(exist_ok=True)
        _export(layer, self._clips / f"{k:06d}.usdc")
        if not set(attrs) <= self._clip_attrs:  # the manifest declares every attribute the clips hold
            self._clip_attrs |= set(attrs)
            manifest = Usd.ClipsAPI.GenerateClipManifestFromLayers([layer], Sdf.Path("/World"))
            if k:  # keep those of the earlier clips
                old = Sdf.Layer.FindOrOpen(str(self._clips / "manifest.usda"))
                manifest = Usd.ClipsAPI.GenerateClipManifestFromLayers([old, manifest], Sdf.Path("/World"))
            _export(manifest, self._clips / "manifest.usda")
        self._clip_starts.append(self._block[0][0])
        self._block, self._block_bytes = [], 0

    def _author_clips(self):
        """The root's list of clips: clip k active from its first frame; clip time = stage time."""
        name = self._clips.name
        clips = Usd.ClipsAPI(self._stage.GetPrimAtPath("/World"))
        clips.SetClipAssetPaths([Sdf.AssetPath(f"./{name}/{k:06d}.usdc") for k in range(len(self._clip_starts))])
        clips.SetClipPrimPath("/World")
        clips.SetClipManifestAssetPath(Sdf.AssetPath(f"./{name}/manifest.usda"))
        clips.SetClipActive([(s, float(k)) for k, s in enumerate(self._clip_starts)])
        last = float(max(self._frames - 1, 0))
        clips.SetClipTimes([(s, s) for s in self._clip_starts] + ([(last, last)] if last > self._clip_starts[-1] else []))

    def _save(self):
        """Write the frames held as a clip, then the root that lists it: each to a temp file in the same
        directory, flushed, then renamed onto its target."""
        if self._block:
            self._write_clip()
            self._author_clips()
        self._stage.SetEndTimeCode(float(max(self._frames - 1, 0)))
        _export(self._stage.GetRootLayer(), self._path)
        self._saved_frames = self._frames

    def flush(self):
        """Save the frames not on disk yet now (the next clip starts after them)."""
        if self._saved_frames != self._frames:
            self._save()

    def close(self):
        """Save whatever is not on disk yet; idempotent."""
        if not self._closed:
            if self._saved_frames != self._frames:
                self._save()
            self._closed = True

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()  # also on exceptions: keep the frames written so far
        return False


def _open_stage(path):
    """The stage in file ``path``, read from disk; OSError or ValueError naming the path, never pxr's
    own exception (its text is C++ function names and source lines)."""
    p = _as_path("path", path)
    name = os.fspath(path)
    if not p.exists():
        raise FileNotFoundError(f"path={name!r}: no such file")
    if p.is_dir():
        raise IsADirectoryError(f"path={name!r} is a directory, not a USD file")
    if p.stat().st_size == 0:  # what a run killed before its first save would leave, were saves not atomic
        raise ValueError(f"path={name!r} is empty (0 bytes), not a USD file")
    try:
        # By its path, so the clips' relative asset paths resolve; a layer still open elsewhere (stale while
        # a run is saving) is reloaded from the disk first.
        layer = Sdf.Layer.Find(name)
        if layer is not None:
            layer.Reload(force=True)
        layer = Sdf.Layer.FindOrOpen(name)
        stage = Usd.Stage.Open(layer, Usd.Stage.LoadAll) if layer is not None else None
    except Tf.ErrorException as e:
        raise ValueError(f"path={name!r} is not a readable USD file: {_pxr_reason(e)}") from None
    if stage is None:
        raise ValueError(f"path={name!r} is not a readable USD file")
    return stage


def _primvar(pi, name, dtype, n):
    """A per-instance primvar's values (files from before it was written: zeros)."""
    pv = UsdGeom.PrimvarsAPI(pi.GetPrim()).GetPrimvar(name)
    value = pv.Get() if pv and pv.HasValue() else None
    return np.zeros(n, dtype) if value is None else np.asarray(value, dtype)


def read_usd(path):
    """Read a file written by UsdWriter back into numpy arrays (SI units, rad/s, xyzw quaternions)."""
    stage = _open_stage(path)
    pi = next((UsdGeom.PointInstancer(p) for p in stage.Traverse() if p.IsA(UsdGeom.PointInstancer)), None)
    if pi is None:
        raise ValueError(f"path={os.fspath(path)!r} holds no PointInstancer")
    times = pi.GetPositionsAttr().GetTimeSamples()
    if pi.GetIdsAttr().GetNumTimeSamples():  # particles come and go: per-frame lists
        def frames(attr, dtype, k=None):
            out = [np.asarray(attr.Get(Usd.TimeCode(t)), dtype) for t in times]
            return [a.reshape(-1, k) if k else a for a in out]

        api = UsdGeom.PrimvarsAPI(pi.GetPrim())
        return {"fps": stage.GetTimeCodesPerSecond(), "frames": len(times), "varying": True,
                "ids": frames(pi.GetIdsAttr(), np.int64),
                "radii": frames(api.GetPrimvar("radius").GetAttr(), np.float64),
                "materials": frames(api.GetPrimvar("materialIndex").GetAttr(), np.int64),
                "positions": frames(pi.GetPositionsAttr(), np.float32, 3),
                "orientations": frames(pi.GetOrientationsAttr(), np.float32, 4),
                "velocities": frames(pi.GetVelocitiesAttr(), np.float32, 3),
                "angular_velocities": [np.radians(a) for a in frames(pi.GetAngularVelocitiesAttr(), np.float64, 3)]}
    ids = np.asarray(pi.GetIdsAttr().Get(), np.int64)

    def samples(attr, dtype, k):  # (F, N, k), also for F = 0
        a = [np.asarray(attr.Get(Usd.TimeCode(t)), dtype) for t in times]
        return np.array(a, dtype).reshape(len(times), ids.size, k)

    return {
        "fps": stage.GetTimeCodesPerSecond(),
        "frames": len(times),
        "ids": ids,
        "radii": np.asarray(pi.GetScalesAttr().Get(), np.float64)[:, 0],
        "materials": _primvar(pi, "materialIndex", np.int64, ids.size),
        "positions": samples(pi.GetPositionsAttr(), np.float32, 3),
        "orientations": samples(pi.GetOrientationsAttr(), np.float32, 4),
        "velocities": samples(pi.GetVelocitiesAttr(), np.float32, 3),
        "angular_velocities": np.radians(samples(pi.GetAngularVelocitiesAttr(), np.float64, 3)),
    }


def read_frame(path, frame: int) -> dict:
    """One frame of a file written by UsdWriter (frame < 0 counts from the end), without reading the
    others: {"frames", "frame", "ids", "radii", "materials", "positions", "orientations", "velocities",
    "angular_velocities"} (SI units, rad/s). ValueError naming ``frame`` when it is out of range."""
    stage = _open_stage(path)
    pi = next((UsdGeom.PointInstancer(p) for p in stage.Traverse() if p.IsA(UsdGeom.PointInstancer)), None)
    if pi is None:
        raise ValueError(f"path={os.fspath(path)!r} holds no PointInstancer")
    times = pi.GetPositionsAttr().GetTimeSamples()
    f = len(times)
    k = checks.integer("frame", frame)
    k = k + f if k < 0 else k
    if not 0 <= k < f:
        raise ValueError(f"frame={frame} is out of range; allowed: 0..{f - 1} (or -{f}..-1 from the end)"
                         if f else f"frame={frame}: the file {os.fspath(path)!r} holds no frames")
    t = Usd.TimeCode(times[k])

    def get(attr, dtype, width=None):
        a = np.asarray(attr.Get(t), dtype)
        return a.reshape(-1, width) if width else a

    api = UsdGeom.PrimvarsAPI(pi.GetPrim())
    out = {"frames": f, "frame": k, "ids": get(pi.GetIdsAttr(), np.int64),
           "radii": get(api.GetPrimvar("radius").GetAttr(), np.float64),
           "positions": get(pi.GetPositionsAttr(), np.float32, 3),
           "orientations": get(pi.GetOrientationsAttr(), np.float32, 4),
           "velocities": get(pi.GetVelocitiesAttr(), np.float32, 3),
           "angular_velocities": np.radians(get(pi.GetAngularVelocitiesAttr(), np.float64, 3))}
    out["materials"] = get(api.GetPrimvar("materialIndex").GetAttr(), np.int64) if api.GetPrimvar(
        "materialIndex").HasValue() else np.zeros(len(out["ids"]), np.int64)
    return out


def main(argv=None):
    parser = argparse.ArgumentParser(prog="python -m warp_dem.usd", description=__doc__.splitlines()[0])
    parser.add_argument("--write-prototype", metavar="PATH", required=True,
                        help="write the sphere-with-marker prototype as a standalone stage")
    write_prototype(parser.parse_args(argv).write_prototype)


if __name__ == "__main__":
    main()
