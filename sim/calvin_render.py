"""calvin_env's two cameras, rendered faster and equal bit for bit to its own renders.

calvin_env renders with PyBullet's CPU renderer (TinyRenderer), which transforms every triangle of
every visual shape, skips a shape whose colour has alpha 0, and discards a triangle whose three
vertices lie behind the camera's eye. The robot's arm links hold about 100 k of its 130 k triangles,
yet in both cameras most of them reach no pixel: the gripper camera sits on the hand, with the arm
behind it or beside its view, and the static camera's narrow view (10 degrees) leaves the arm's lower
links below the image. Each render still transforms them. Here a link whose mesh box lies wholly
behind the eye, or wholly in front of it and beyond one side of the view, is hidden (alpha 0) for
that render call and its colour restored after: no triangle of it could reach a pixel, so the
image, depth and segmentation are the ones calvin_env's own render gives (tests/test_calvin_render.py
checks all three on a replayed demonstration; policy.tools.bench_calvin compares every frame of its run).
The test is conservative: a box that straddles the eye plane or an edge of the view stays.

What was tried and left out: rendering the table and floor once for the static camera and merging
them with a render of what moves, as sim.cameras does for our simulator. PyBullet returns depth
through a float formula that inverts the order of fragments one float apart (measured: a block's
edge against the table), and every frame had such near-ties where blocks rest on the table, so a
merge from the returned depth cannot be exact.

``CameraCalls`` stands in for the pybullet module inside calvin_env's camera modules (the same
calls); a client registered with a ``FastRender`` renders through it, and a client registered with
``keep_segmentation`` has its last segmentation mask of each image size kept (sim.calvin reads it
for the oracle segmenter).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

MARGIN = 1e-3  # clip-space slack of the culling tests (metres at the eye plane, a fraction at the sides)


def mesh_box(path: str, scale) -> np.ndarray | None:
    """The 8 corners of a mesh file's axis-aligned box (scaled), or None when it cannot be read."""
    p = Path(path)
    try:
        if p.suffix.lower() == ".obj":
            pts = np.array([line.split()[1:4] for line in p.read_text(errors="replace").splitlines()
                            if line.startswith("v ")], dtype=np.float64)
        elif p.suffix.lower() == ".stl":
            pts = _stl_points(p)
        else:
            return None
    except (OSError, ValueError):
        return None
    if pts is None or len(pts) == 0:
        return None
    pts = pts * np.asarray(scale, np.float64)
    lo, hi = pts.min(0), pts.max(0)
    return np.array([[x, y, z] for x in (lo[0], hi[0]) for y in (lo[1], hi[1]) for z in (lo[2], hi[2])])


def _stl_points(path: Path) -> np.ndarray | None:
    data = path.read_bytes()
    if data[:5].lower() == b"solid" and b"facet" in data[:512]:
        return np.array([line.split()[1:4] for line in data.decode(errors="replace").splitlines()
                         if line.strip().startswith("vertex")], dtype=np.float64)
    n = int(np.frombuffer(data[80:84], "<u4")[0])
    if len(data) < 84 + 50 * n:
        return None
    rec = np.frombuffer(data[84:84 + 50 * n], np.dtype([("n", "<f4", 3), ("v", "<f4", (3, 3)), ("a", "<u2")]))
    return rec["v"].reshape(-1, 3).astype(np.float64)


def clip_matrix(view, projection) -> np.ndarray:
    """PyBullet's column-major view and projection matrices as one world -> clip matrix."""
    v = np.asarray(view, np.float64).reshape(4, 4).T
    p = np.asarray(projection, np.float64).reshape(4, 4).T
    return p @ v


def unseen(clip: np.ndarray, corners: np.ndarray) -> bool:
    """Whether nothing inside the box ``corners`` (world, 8 x 3) can reach a pixel of the camera ``clip``:
    wholly behind the eye (TinyRenderer discards such triangles), or wholly in front of it and beyond
    one side of the view (every vertex projects off the image)."""
    h = np.c_[corners, np.ones(len(corners))] @ clip.T
    w = h[:, 3]
    if (w < -MARGIN).all():
        return True
    if not (w > MARGIN).all():
        return False
    for k in (0, 1):
        if (h[:, k] > w * (1 + MARGIN)).all() or (h[:, k] < -w * (1 + MARGIN)).all():
            return True
    return False


class FastRender:
    """Renders calvin_env's cameras in one physics client with ``cull_body``'s unseen links hidden."""

    def __init__(self, module, cid: int, cull_body: int) -> None:
        self.p, self.cid, self.cull_body = module, cid, cull_body
        shapes = module.getVisualShapeData(cull_body, physicsClientId=cid)
        links = [s[1] for s in shapes]
        if len(set(links)) != len(links):
            raise ValueError(f"body {cull_body} has a link with several visual shapes; FastRender hides whole links")
        self.boxes: dict[int, np.ndarray] = {}
        for s in shapes:
            if s[1] < 0 or s[2] != module.GEOM_MESH:
                continue  # the base and primitive shapes are never hidden
            box = mesh_box(s[4].decode(errors="replace"), s[3])
            if box is not None:
                rot = np.array(module.getMatrixFromQuaternion(s[6])).reshape(3, 3)
                self.boxes[s[1]] = box @ rot.T + np.asarray(s[5])  # in the link's frame
        self._links = sorted(self.boxes)
        self.stats = {"renders": 0, "hidden_links": 0}

    def unseen_links(self, view, projection) -> list[int]:
        """The culled body's links that cannot reach a pixel of the camera (view, projection)."""
        p, cid = self.p, self.cid
        clip = clip_matrix(view, projection)
        # the link frames as the last physics step left them (what the renderer draws; computing the
        # forward kinematics here would change what calvin_env's robot observation reads next)
        states = p.getLinkStates(self.cull_body, self._links, physicsClientId=cid)
        out = []
        for link, st in zip(self._links, states):
            rot = np.array(p.getMatrixFromQuaternion(st[5])).reshape(3, 3)
            if unseen(clip, self.boxes[link] @ rot.T + np.asarray(st[4])):
                out.append(link)
        return out

    def __call__(self, **kw):
        p, cid, body = self.p, self.cid, self.cull_body
        kw["physicsClientId"] = cid
        if set(kw) - {"width", "height", "viewMatrix", "projectionMatrix", "flags", "physicsClientId"}:
            return p.getCameraImage(**kw)  # light or shadow settings: a hidden link might cast a shadow
        self.stats["renders"] += 1
        hidden = self.unseen_links(kw["viewMatrix"], kw["projectionMatrix"])
        if not hidden:
            return p.getCameraImage(**kw)
        self.stats["hidden_links"] += len(hidden)
        colors = {s[1]: s[7] for s in p.getVisualShapeData(body, physicsClientId=cid)}
        for link in hidden:
            p.changeVisualShape(body, link, rgbaColor=[*colors[link][:3], 0.0], physicsClientId=cid)
        try:
            return p.getCameraImage(**kw)
        finally:
            for link in hidden:
                p.changeVisualShape(body, link, rgbaColor=list(colors[link]), physicsClientId=cid)


class CameraCalls:
    """Stands in for the pybullet module in calvin_env's camera modules: the same calls, but a
    registered client's getCameraImage goes through its FastRender, and its segmentation masks are
    kept (by image size) when asked."""

    def __init__(self, module) -> None:
        self._module = module
        self.fast: dict[int, FastRender] = {}
        self.keep: set[int] = set()
        self.masks: dict[tuple[int, int, int], np.ndarray] = {}

    def __getattr__(self, name):
        return getattr(self._module, name)

    def register(self, cid: int, fast: FastRender | None, keep_segmentation: bool) -> None:
        if fast is not None:
            self.fast[cid] = fast
        if keep_segmentation:
            self.keep.add(cid)

    def unregister(self, cid: int) -> None:
        self.fast.pop(cid, None)
        self.keep.discard(cid)
        for k in [k for k in self.masks if k[0] == cid]:
            del self.masks[k]

    def getCameraImage(self, *args, **kwargs):  # noqa: N802 - pybullet's name
        cid = int(kwargs.get("physicsClientId", 0))
        if cid in self.keep:
            kwargs.setdefault("flags", self._module.ER_SEGMENTATION_MASK_OBJECT_AND_LINKINDEX)
        fast = self.fast.get(cid)
        image = fast(**kwargs) if fast is not None and not args else self._module.getCameraImage(*args, **kwargs)
        if cid in self.keep:
            w, h = int(image[0]), int(image[1])
            self.masks[(cid, w, h)] = np.asarray(image[4], dtype=np.int64).reshape(h, w)
        return image


_CALLS: CameraCalls | None = None


def camera_calls() -> CameraCalls:
    """The stand-in, put into calvin_env's camera modules once per process."""
    global _CALLS
    if _CALLS is None:
        import pybullet

        import calvin_env.camera.gripper_camera as gc
        import calvin_env.camera.static_camera as sc

        _CALLS = CameraCalls(pybullet)
        sc.p = gc.p = _CALLS
    return _CALLS
