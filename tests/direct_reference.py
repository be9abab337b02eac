"""Independent float64 reference for direct illumination (type = "direct").

Nothing here comes from clrender: the TOML, OBJ and MTL files are parsed
again, the camera ray follows the TinyRender conventions page, the first hit
is a brute-force float64 ray/triangle test against every triangle, and the
light integral

    L = sum_e  integral over e's mesh of  Ke [wi . n_e(x) < 0] f(wo, wi) cos_i |wi . ng_e| / d^2 V(p, x) dA

(one-sided emission about the emitter's interpolated normal, TinyRender's
modified Phong or Lambertian f cos, visibility V by float64 ray casting) is
computed by adaptive quadrature: Radon's 7-point rule (degree 5) on every
emitter triangle and on its four children, splitting the triangles whose two
estimates disagree until the estimated error is below `rel_tol` of the total.
Sphere lights are integrated as the triangle meshes that rays hit.  No Monte
Carlo anywhere.
"""

from dataclasses import dataclass
import math
from pathlib import Path
import tomllib

import numpy as np

# Radon's 7-point rule on a triangle: barycentrics and weights (sum 1).
_A1, _B1 = (6.0 - math.sqrt(15.0)) / 21.0, (9.0 + 2.0 * math.sqrt(15.0)) / 21.0
_A2, _B2 = (6.0 + math.sqrt(15.0)) / 21.0, (9.0 - 2.0 * math.sqrt(15.0)) / 21.0
_W1, _W2 = (155.0 - math.sqrt(15.0)) / 1200.0, (155.0 + math.sqrt(15.0)) / 1200.0
RADON_BARY = np.array([[1 / 3, 1 / 3, 1 / 3],
                       [_A1, _A1, _B1], [_A1, _B1, _A1], [_B1, _A1, _A1],
                       [_A2, _A2, _B2], [_A2, _B2, _A2], [_B2, _A2, _A2]])
RADON_WEIGHTS = np.array([9.0 / 40.0, _W1, _W1, _W1, _W2, _W2, _W2])


# ---------------------------------------------------------------- scene files

@dataclass
class Material:
    kd: np.ndarray
    ks: np.ndarray
    ns: float
    ke: np.ndarray
    illum: int


@dataclass
class Scene:
    tris: np.ndarray          # (T, 3, 3) corner positions
    normals: np.ndarray       # (T, 3, 3) corner normals (unit)
    shape: np.ndarray         # (T,) shape index of each triangle
    shape_names: list
    shape_materials: list     # Material of each shape (of its first face)
    eye: np.ndarray
    at: np.ndarray
    up: np.ndarray
    fov: float
    width: int
    height: int

    def emitters(self):
        return [s for s, m in enumerate(self.shape_materials) if m.ke.max() > 0.0]

    def shape_tris(self, s):
        return np.nonzero(self.shape == s)[0]


def _read_mtl(path):
    materials, current = {}, None
    for line in Path(path).read_text().splitlines():
        tok = line.split("#", 1)[0].split()
        if not tok:
            continue
        if tok[0] == "newmtl":
            current = {"Kd": [0.0] * 3, "Ks": [0.0] * 3, "Ke": [0.0] * 3, "Ns": 1.0, "illum": 2}
            materials[" ".join(tok[1:])] = current
        elif current is not None and tok[0] in ("Kd", "Ks", "Ke"):
            current[tok[0]] = [float(v) for v in tok[1:4]]
        elif current is not None and tok[0] == "Ns":
            current["Ns"] = float(tok[1])
        elif current is not None and tok[0] == "illum":
            current["illum"] = int(tok[1])
    return {name: Material(np.array(m["Kd"]), np.array(m["Ks"]), m["Ns"], np.array(m["Ke"]), m["illum"])
            for name, m in materials.items()}


def _read_obj(path):
    """Every `o` is one shape (material of its first face); polygons are fans;
    `v//vn` corner normals are kept (geometric normal where a corner has none)."""
    path = Path(path)
    v, vn, materials = [], [], {}
    shapes = []                      # [name, material name or None, [(pos idx, normal idx) ...]]
    current_mtl = None
    for line in path.read_text().splitlines():
        tok = line.split("#", 1)[0].split()
        if not tok:
            continue
        tag = tok[0]
        if tag == "v":
            v.append([float(t) for t in tok[1:4]])
        elif tag == "vn":
            vn.append([float(t) for t in tok[1:4]])
        elif tag == "mtllib":
            materials.update(_read_mtl(path.parent / " ".join(tok[1:])))
        elif tag in ("o", "g"):
            shapes.append([" ".join(tok[1:]), None, []])
        elif tag == "usemtl":
            current_mtl = " ".join(tok[1:])
        elif tag == "f":
            if not shapes:
                shapes.append(["default", None, []])
            if shapes[-1][1] is None:
                shapes[-1][1] = current_mtl
            corners = []
            for c in tok[1:]:
                parts = c.split("/")
                pi = int(parts[0])
                ni = int(parts[2]) if len(parts) > 2 and parts[2] else None
                corners.append((pi - 1 if pi > 0 else len(v) + pi,
                                None if ni is None else (ni - 1 if ni > 0 else len(vn) + ni)))
            for k in range(1, len(corners) - 1):
                shapes[-1][2].append((corners[0], corners[k], corners[k + 1]))
    v, vn = np.array(v, float), np.array(vn, float) if vn else np.zeros((0, 3))
    tris, normals, shape_of, names, mats = [], [], [], [], []
    for name, mtl, faces in shapes:
        if not faces:
            continue
        for face in faces:
            p = np.array([v[c[0]] for c in face])
            ng = np.cross(p[1] - p[0], p[2] - p[0])
            ng /= np.linalg.norm(ng)
            n = np.array([vn[c[1]] if c[1] is not None else ng for c in face])
            tris.append(p)
            normals.append(n / np.linalg.norm(n, axis=1, keepdims=True))
            shape_of.append(len(names))
        names.append(name)
        mats.append(materials.get(mtl, Material(np.zeros(3), np.zeros(3), 1.0, np.zeros(3), 2)))
    return np.array(tris), np.array(normals), np.array(shape_of), names, mats


def load(toml_path, overrides=None):
    """A TinyRender scene; overrides as {"film.width": 60, ...}."""
    toml_path = Path(toml_path)
    conf = tomllib.loads(toml_path.read_text())
    for key, value in (overrides or {}).items():
        section, name = key.split(".")
        conf.setdefault(section, {})[name] = value
    tris, normals, shape, names, mats = _read_obj(toml_path.parent / conf["input"]["objfile"])
    cam, film = conf["camera"], conf.get("film", {})
    return Scene(tris, normals, shape, names, mats, np.array(cam["eye"], float), np.array(cam["at"], float),
                 np.array(cam["up"], float), float(cam.get("fov", 30.0)), int(film.get("width", 768)),
                 int(film.get("height", 576)))


# ---------------------------------------------------------------- rays

def _unit(v):
    return v / np.linalg.norm(v, axis=-1, keepdims=True)


def camera_rays(scene, fx, fy):
    """Rays through film positions (fx, fy) in pixels (pixel centres are
    x + 0.5): full vertical field of view, row 0 at the top."""
    forward = _unit(scene.at - scene.eye)
    right = _unit(np.cross(forward, scene.up))
    up = np.cross(right, forward)
    half = math.tan(math.radians(scene.fov) / 2.0)
    sx = 2.0 * np.asarray(fx, float) / scene.width - 1.0
    sy = 1.0 - 2.0 * np.asarray(fy, float) / scene.height
    d = forward + (sx * half * scene.width / scene.height)[..., None] * right + (sy * half)[..., None] * up
    return scene.eye, _unit(d)


def ray_triangles(origins, dirs, tris, tmin, tmax):
    """Moller-Trumbore for rays (R, 3) against triangles (T, 3, 3): (R, T)
    distances (inf where the ray misses or t is outside (tmin, tmax)) and
    barycentrics of corners 1 and 2."""
    v0 = tris[:, 0]
    e1, e2 = tris[:, 1] - v0, tris[:, 2] - v0
    dx, dy, dz = (dirs[:, k, None] for k in range(3))
    px = dy * e2[None, :, 2] - dz * e2[None, :, 1]
    py = dz * e2[None, :, 0] - dx * e2[None, :, 2]
    pz = dx * e2[None, :, 1] - dy * e2[None, :, 0]
    det = e1[None, :, 0] * px + e1[None, :, 1] * py + e1[None, :, 2] * pz
    tx, ty, tz = (origins[:, k, None] - v0[None, :, k] for k in range(3))
    with np.errstate(divide="ignore", invalid="ignore"):
        inv = 1.0 / det
        u = (tx * px + ty * py + tz * pz) * inv
        qx = ty * e1[None, :, 2] - tz * e1[None, :, 1]
        qy = tz * e1[None, :, 0] - tx * e1[None, :, 2]
        qz = tx * e1[None, :, 1] - ty * e1[None, :, 0]
        w = (dx * qx + dy * qy + dz * qz) * inv
        t = (e2[None, :, 0] * qx + e2[None, :, 1] * qy + e2[None, :, 2] * qz) * inv
    hit = (det != 0.0) & (u >= 0.0) & (w >= 0.0) & (u + w <= 1.0) & (t > tmin) & (t < tmax[:, None])
    return np.where(hit, t, np.inf), u, w


def first_hits(scene, origins, dirs, chunk=64):
    """Closest triangle along each ray: (t, triangle, b1, b2), t = inf on a miss."""
    origins = np.broadcast_to(origins, dirs.shape)
    out = [], [], [], []
    for s in range(0, len(dirs), chunk):
        o, d = origins[s:s + chunk], dirs[s:s + chunk]
        t, u, w = ray_triangles(o, d, scene.tris, 0.0, np.full(len(d), np.inf))
        k = np.argmin(t, axis=1)
        r = np.arange(len(k))
        for column, value in zip(out, (t[r, k], k, u[r, k], w[r, k])):
            column.append(value)
    return [np.concatenate(c) for c in out]


class Occluders:
    """Every triangle of the scene grouped by shape, with each shape's
    bounding sphere to skip the rays that cannot reach it."""

    def __init__(self, scene):
        self.scene = scene
        self.groups = []
        for s in range(len(scene.shape_names)):
            tris = scene.tris[scene.shape_tris(s)]
            corners = tris.reshape(-1, 3)
            center = 0.5 * (corners.min(axis=0) + corners.max(axis=0))
            radius = np.linalg.norm(corners - center, axis=1).max() * (1.0 + 1e-9) + 1e-12
            self.groups.append((s, tris, center, radius))

    def blocked(self, p, dirs, dist, skip_shape=None, chunk=4096):
        """True where the segment from p along dirs (unit) over (0, dist) hits
        a triangle (of any shape but skip_shape)."""
        blocked = np.zeros(len(dirs), bool)
        tmin = 1e-9 * (1.0 + np.abs(p).max())
        for s, tris, center, radius in self.groups:
            if s == skip_shape:
                continue
            oc = center - p
            b = dirs @ oc
            closest = np.clip(b, 0.0, dist)
            near = np.einsum("ij,ij->i", oc[None] - closest[:, None] * dirs, oc[None] - closest[:, None] * dirs)
            cand = np.nonzero((near <= radius * radius) & ~blocked)[0]
            for c in range(0, len(cand), max(1, chunk * 64 // max(len(tris), 1))):
                idx = cand[c:c + max(1, chunk * 64 // max(len(tris), 1))]
                t, _, _ = ray_triangles(np.broadcast_to(p, (len(idx), 3)), dirs[idx], tris, tmin,
                                        dist[idx] * (1.0 - 1e-9))
                blocked[idx] |= np.isfinite(t).any(axis=1)
        return blocked


# ---------------------------------------------------------------- BSDF

def fcos(material, n, wo, wi):
    """f cos_i (3 channels) for directions wi (k, 3): illum 7 Lambertian, any
    other illum TinyRender's modified Phong with the energy scale."""
    kd, ks = material.kd, material.ks if material.illum != 7 else np.zeros(3)
    peak = (kd + ks).max()
    scale = 0.99 / peak if peak > 1.0 else 1.0
    cos_i = wi @ n
    value = np.repeat((kd / np.pi)[None], len(wi), axis=0)
    if material.illum != 7 and ks.max() > 0.0:
        wr = 2.0 * (n @ wo) * n - wo
        lobe = np.maximum(wi @ wr, 0.0) ** material.ns
        value = value + ks[None] * ((material.ns + 2.0) / (2.0 * np.pi) * lobe)[:, None]
    return scale * value * np.maximum(cos_i, 0.0)[:, None]


# ---------------------------------------------------------------- light integral

def _is_convex(tris):
    corners = tris.reshape(-1, 3)
    inside = corners.mean(axis=0)
    ng = np.cross(tris[:, 1] - tris[:, 0], tris[:, 2] - tris[:, 0])
    ng /= np.linalg.norm(ng, axis=1, keepdims=True)
    ng *= np.sign(np.einsum("ij,ij->i", tris[:, 0] - inside, ng))[:, None]
    size = np.linalg.norm(corners - inside, axis=1).max()
    return bool(np.all((corners[None] - tris[:, :1]) @ ng[..., None] <= 2e-4 * size)), ng


class Emitter:
    def __init__(self, scene, s):
        idx = scene.shape_tris(s)
        self.shape = s
        self.ke = scene.shape_materials[s].ke
        self.tris = scene.tris[idx]
        self.normals = scene.normals[idx]
        ng = np.cross(self.tris[:, 1] - self.tris[:, 0], self.tris[:, 2] - self.tris[:, 0])
        self.ng = ng / np.linalg.norm(ng, axis=1, keepdims=True)
        self.planar = bool(np.all(np.abs((self.tris.reshape(-1, 3) - self.tris[0, 0]) @ self.ng[0]) <=
                                  1e-9 * (1.0 + np.abs(self.tris).max())))
        self.convex, self.outward = (False, None) if self.planar else _is_convex(self.tris)


def _children(corners, normals):
    """The 4 midpoint children of triangles (k, 3, 3): (4k, 3, 3) corners and
    linearly interpolated corner normals, and which parent each came from."""
    out = []
    for arr in (corners, normals):
        a, b, c = arr[:, 0], arr[:, 1], arr[:, 2]
        ab, bc, ca = 0.5 * (a + b), 0.5 * (b + c), 0.5 * (c + a)
        out.append(np.concatenate([np.stack(t, axis=1) for t in ((a, ab, ca), (ab, b, bc), (ca, bc, c),
                                                                  (bc, ca, ab))]))
    parent = np.tile(np.arange(len(corners)), 4)
    return out[0], out[1], parent


class Shading:
    """Everything the integrand needs at one shading point."""

    def __init__(self, scene, occluders, p, n, wo, material):
        self.scene, self.occluders = scene, occluders
        self.p, self.n, self.wo, self.material = p, n, wo, material

    def rule(self, corners, normals, ng, ke, shape, self_shadow_free):
        """Radon's rule on each triangle: (k, 3) integrals and the point count."""
        k = len(corners)
        points = np.einsum("qc,tcx->tqx", RADON_BARY, corners).reshape(-1, 3)
        nrm = np.einsum("qc,tcx->tqx", RADON_BARY, normals).reshape(-1, 3)
        ngr = np.repeat(ng, 7, axis=0)
        to = points - self.p
        dist = np.linalg.norm(to, axis=1)
        wi = to / dist[:, None]
        g = fcos(self.material, self.n, self.wo, wi)
        emits = np.einsum("ij,ij->i", wi, nrm) < 0.0
        weight = np.abs(np.einsum("ij,ij->i", wi, ngr)) / dist ** 2 * emits
        live = np.nonzero((weight > 0.0) & (g.max(axis=1) > 0.0))[0]
        if len(live):
            skip = shape if self_shadow_free else None
            occ = self.occluders.blocked(self.p, wi[live], dist[live], skip_shape=skip)
            weight[live[occ]] = 0.0
        else:
            weight[:] = 0.0
        area = 0.5 * np.linalg.norm(np.cross(corners[:, 1] - corners[:, 0], corners[:, 2] - corners[:, 0]), axis=1)
        vals = (g * weight[:, None]).reshape(k, 7, 3)
        return np.einsum("q,tqc->tc", RADON_WEIGHTS, vals) * area[:, None] * ke[None], len(points)

    def emitter_tris(self, em):
        """The emitter's triangles that can contribute from p, and whether its
        own mesh can be left out of the shadow rays (convex: only the
        triangles that face p, which nothing of the mesh hides; planar: no
        triangle can hide another from a point off the plane)."""
        keep = np.ones(len(em.tris), bool)
        # Wholly below the tangent plane: cos_i <= 0 at every point.
        keep &= ((em.tris - self.p) @ self.n > 0.0).any(axis=1)
        if em.convex:
            keep &= np.einsum("ij,ij->i", self.p - em.tris[:, 0], em.outward) > 0.0
        return keep, em.convex or em.planar


def direct_light(scene, occluders, emitters, p, n, wo, material, rel_tol=1e-4, max_points=3_000_000,
                 min_angle=None):
    """(L, estimated absolute error, points used) at shading point p.

    Starts from every emitter triangle subdivided until it subtends less than
    min_angle (default: the Phong lobe's width / 4 within 8 widths of the
    lobe's axis, elsewhere 0.1 rad), then
    splits the triangles with the largest |children - parent| until the sum of
    those differences is below rel_tol of L."""
    sh = Shading(scene, occluders, p, n, wo, material)
    lobe_axis, lobe_reach = None, None
    if min_angle is None:
        min_angle = 0.1
        if material.illum != 7 and material.ks.max() > 0.0:
            min_angle = min(min_angle, 0.25 * math.sqrt(2.0 / material.ns))
            if min_angle < 0.1:
                lobe_axis = 2.0 * (n @ wo) * n - wo
                lobe_reach = 8.0 * math.sqrt(1.0 / material.ns)
    total, err_sum, points = np.zeros(3), 0.0, 0
    leaves = []     # (corners, normals, ng, ke, shape, free, own estimate)
    for em in emitters:
        keep, free = sh.emitter_tris(em)
        corners, normals, ng = em.tris[keep], em.normals[keep], em.ng[keep]
        while len(corners):
            size = np.linalg.norm(corners - corners[:, [1, 2, 0]], axis=2).max(axis=1)
            reach = np.linalg.norm(corners - p, axis=2).min(axis=1)
            big = size > min_angle * reach
            if lobe_axis is not None:
                # Only near the lobe: 8 widths out, cos^n < 1e-13 of its peak.
                centre = corners.mean(axis=1) - p
                centre /= np.linalg.norm(centre, axis=1, keepdims=True)
                off = np.arccos(np.clip(centre @ lobe_axis, -1.0, 1.0)) - size / reach
                big &= off < lobe_reach
            if not big.any():
                break
            c2, n2, parent = _children(corners[big], normals[big])
            corners = np.concatenate([corners[~big], c2])
            normals = np.concatenate([normals[~big], n2])
            ng = np.concatenate([ng[~big], ng[big][parent]])
        if len(corners):
            est, used = sh.rule(corners, normals, ng, em.ke, em.shape, free)
            points += used
            leaves.append([corners, normals, ng, em.ke, em.shape, free, est])
    # Refinement: each leaf's children; accept where they agree with the parent.
    pending = leaves
    done = []
    while pending:
        new_pending = []
        level_children = []
        for corners, normals, ng, ke, shape, free, est in pending:
            c2, n2, parent = _children(corners, normals)
            ce, used = sh.rule(c2, n2, ng[parent], ke, shape, free)
            points += used
            summed = np.zeros_like(est)
            np.add.at(summed, parent, ce)
            err = np.abs(summed - est).max(axis=1)
            level_children.append((corners, normals, ng, ke, shape, free, est, c2, n2, parent, ce, summed, err))
        value = sum(s[11].sum(axis=0) for s in level_children) + sum(d.sum(axis=0) for d in done)
        errors = np.concatenate([s[12] for s in level_children])
        budget = rel_tol * max(value.max(), 1e-300)
        if errors.sum() <= budget or points > max_points:
            total = value
            err_sum = errors.sum()
            break
        # Split the largest errors until what stays unsplit is within budget / 2.
        order = np.sort(errors)
        cum = np.cumsum(order)
        threshold = order[np.searchsorted(cum, 0.5 * budget, side="right")] if cum[-1] > 0.5 * budget else np.inf
        for corners, normals, ng, ke, shape, free, est, c2, n2, parent, ce, summed, err in level_children:
            split = err >= threshold
            done.append(summed[~split])
            if split.any():
                take = np.isin(parent, np.nonzero(split)[0])
                new_pending.append([c2[take], n2[take], ng[parent][take], ke, shape, free, ce[take]])
        pending = new_pending
    else:
        total = sum(d.sum(axis=0) for d in done) if done else np.zeros(3)
    return total, err_sum, points


def pixel_radiance(scene, fx, fy, rel_tol=1e-4, occluders=None, emitters=None):
    """Reference radiance through film positions (fx, fy) (arrays, pixels).
    Returns (L (k, 3), estimated abs error (k,), shape seen (k,))."""
    occluders = occluders or Occluders(scene)
    emitters = emitters or [Emitter(scene, s) for s in scene.emitters()]
    fx, fy = np.atleast_1d(fx).astype(float), np.atleast_1d(fy).astype(float)
    eye, dirs = camera_rays(scene, fx, fy)
    t, k, b1, b2 = first_hits(scene, eye[None], dirs)
    out, errs = np.zeros((len(fx), 3)), np.zeros(len(fx))
    seen = np.where(np.isfinite(t), scene.shape[k], -1)
    for i in range(len(fx)):
        if not np.isfinite(t[i]):
            continue
        material = scene.shape_materials[seen[i]]
        if material.ke.max() > 0.0:
            out[i] = material.ke
            continue
        tri, nrm = scene.tris[k[i]], scene.normals[k[i]]
        bary = np.array([1.0 - b1[i] - b2[i], b1[i], b2[i]])
        p = bary @ tri
        n = _unit(bary @ nrm)
        out[i], errs[i], _ = direct_light(scene, occluders, emitters, p, n, -dirs[i], material, rel_tol)
    return out, errs, seen
