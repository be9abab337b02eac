"""Generate clrender's own MIS scene (OBJ + MTL + TOMLs) in this folder.

Four glossy plates of rising Phong exponent (20, 150, 1200, 8000), each tilted
on its own so that the camera sees in it the mirror image of a row of four
sphere lights of rising radius and falling radiance (equal power: Ke ~ 1/r^2),
over a diffuse floor with a back wall, and a small quad (mesh) light above
the plates that exercises triangle-area light sampling next to the sphere
lights.  Sharp lobes reflecting large lights favour BSDF sampling, wide lobes
reflecting small lights favour light sampling; MIS handles both.

  mis.toml           samplingStrategy = "mis" (balance heuristic)
  mis_power.toml     the same with misHeuristic = "power"
  mis_light.toml     emitterSamples only (solid angle / mesh area)
  mis_bsdf.toml      bsdfSamples only

Run from anywhere: python scenes/mis/make_scene.py
"""

from pathlib import Path

import numpy as np

HERE = Path(__file__).resolve().parent
EYE = np.array([0.0, 2.6, 10.5])
AT = np.array([0.0, 0.4, 0.0])

EXPONENTS = (20.0, 150.0, 1200.0, 8000.0)
RADII = (0.06, 0.16, 0.36, 0.7)
POWER = 4.0                     # Ke * r^2 of every sphere light
SPHERE_Y, SPHERE_Z = 3.6, -3.2
SPHERE_X = (-3.3, -1.1, 1.1, 3.3)


def uv_sphere(center, radius, bands=12, sectors=24):
    """Triangles and corner normals of a UV sphere.  The vertex rings are
    symmetric about the equator and contain phi = 0, so TinyRender's rule
    (center = mean of the face corners, radius = max x - center x) recovers
    the sphere exactly."""
    center = np.asarray(center, float)

    def point(i, j):
        theta = np.pi * i / bands
        phi = 2.0 * np.pi * j / sectors
        return np.array([np.sin(theta) * np.cos(phi), np.cos(theta), np.sin(theta) * np.sin(phi)])

    tris = []
    for i in range(bands):
        for j in range(sectors):
            a, b = point(i, j), point(i + 1, j)
            c, d = point(i + 1, j + 1), point(i, j + 1)
            # Outward winding (counter-clockwise seen from outside).
            if i > 0:
                tris.append((a, d, c))
            if i < bands - 1:
                tris.append((a, c, b))
    return [tuple(center + radius * v for v in t) for t in tris], [t for t in tris]


def plate(center, normal, half_width, half_depth):
    """A rectangle facing `normal`, its long side along x."""
    normal = normal / np.linalg.norm(normal)
    side = np.array([1.0, 0.0, 0.0])
    side -= normal * (side @ normal)
    side /= np.linalg.norm(side)
    depth = np.cross(normal, side)
    c = [center + sx * half_width * side + sz * half_depth * depth
         for sx, sz in ((-1, -1), (1, -1), (1, 1), (-1, 1))]
    tris = [(c[0], c[1], c[2]), (c[0], c[2], c[3])]
    if np.cross(c[1] - c[0], c[2] - c[0]) @ normal < 0:
        tris = [(a, cc, b) for a, b, cc in tris]
    return tris, [(normal,) * 3] * 2


def flat(triangles):
    normals = []
    for t in triangles:
        n = np.cross(t[1] - t[0], t[2] - t[0])
        normals.append((n / np.linalg.norm(n),) * 3)
    return triangles, normals


def quad(p0, p1, p2, p3):
    return flat([(p0, p1, p2), (p0, p2, p3)])


def build():
    shapes = []        # (name, material, triangles, corner normals)
    p = np.array
    # Floor and back wall: one diffuse shape, wound to face the camera side.
    s = 12.0
    floor = quad(p([-s, -1.5, -8.0]), p([-s, -1.5, s]), p([s, -1.5, s]), p([s, -1.5, -8.0]))
    wall = quad(p([-s, -1.5, -8.0]), p([s, -1.5, -8.0]), p([s, 10.0, -8.0]), p([-s, 10.0, -8.0]))
    shapes.append(("floor", "floor", floor[0] + wall[0], floor[1] + wall[1]))

    # Plates, back to front, rising exponent; each reflects the light row's center.
    target = p([0.0, SPHERE_Y, SPHERE_Z])
    for k, (z, y) in enumerate(((-0.6, -0.35), (0.5, -0.7), (1.6, -1.0), (2.7, -1.25))):
        center = p([0.0, y, z])
        to_eye = (EYE - center) / np.linalg.norm(EYE - center)
        to_light = (target - center) / np.linalg.norm(target - center)
        tris, normals = plate(center, to_eye + to_light, 3.9, 0.5)
        shapes.append((f"plate{k + 1}", f"plate{k + 1}", tris, normals))

    for k, (x, r) in enumerate(zip(SPHERE_X, RADII)):
        tris, normals = uv_sphere((x, SPHERE_Y, SPHERE_Z), r)
        shapes.append((f"sphere{k + 1}", f"sphere{k + 1}", tris, normals))

    # Quad light above the plates, facing down (a mesh emitter: 2 triangles).
    lq = quad(p([-0.8, 6.5, 3.0]), p([0.8, 6.5, 3.0]), p([0.8, 6.5, 4.2]), p([-0.8, 6.5, 4.2]))
    shapes.append(("panel", "panel", lq[0], lq[1]))
    return shapes


MTL = [("floor", "Kd 0.45 0.45 0.42\nKs 0 0 0\nillum 7")]
MTL += [(f"plate{k + 1}", f"Kd 0.02 0.02 0.02\nKs 0.85 0.85 0.85\nNs {n:g}\nillum 2")
        for k, n in enumerate(EXPONENTS)]
COLORS = ((1.0, 0.45, 0.3), (1.0, 0.9, 0.35), (0.4, 1.0, 0.5), (0.35, 0.55, 1.0))
MTL += [(f"sphere{k + 1}", "Ke {:g} {:g} {:g}".format(*(POWER / r ** 2 * np.array(c))))
        for k, (r, c) in enumerate(zip(RADII, COLORS))]
MTL += [("panel", "Ke 6 6 6")]

TOML = """# clrender's own MIS scene (generated by make_scene.py; do not edit)
[input]
objfile = "mis.obj"

[camera]
eye = [{eye}]
at = [{at}]
up = [0.0, 1.0, 0.0]
fov = 38.0

[film]
width = 480
height = 320

[renderer]
type = "direct"
samplingStrategy = "{strategy}"
emitterSamples = {ne}
bsdfSamples = {nb}
spp = 4
{extra}"""

VARIANTS = {
    "mis": ("mis", 16, 16, ""),
    "mis_power": ("mis", 16, 16, 'misHeuristic = "power"\n'),
    "mis_light": ("mis", 32, 0, ""),
    "mis_bsdf": ("mis", 0, 32, ""),
}


def write(folder=HERE):
    folder = Path(folder)
    lines = ["# clrender MIS scene, generated by make_scene.py", "mtllib mis.mtl"]
    positions, normals_out = {}, {}

    def index(table, v, tag):
        key = tuple(round(float(x), 7) + 0.0 for x in v)
        if key not in table:
            table[key] = len(table) + 1
            lines.append(f"{tag} {key[0]:.7f} {key[1]:.7f} {key[2]:.7f}")
        return table[key]

    for name, material, tris, normals in build():
        lines += [f"o {name}", f"usemtl {material}"]
        for tri, nrm in zip(tris, normals):
            corners = []
            for v, n in zip(tri, nrm):
                n = np.asarray(n, float) / np.linalg.norm(n)
                corners.append(f"{index(positions, v, 'v')}//{index(normals_out, n, 'vn')}")
            lines.append("f " + " ".join(corners))
    (folder / "mis.obj").write_text("\n".join(lines) + "\n")
    (folder / "mis.mtl").write_text("".join(f"newmtl {name}\n{body}\n\n" for name, body in MTL))
    vec = lambda v: ", ".join(f"{x:g}" for x in v)
    for stem, (strategy, ne, nb, extra) in VARIANTS.items():
        (folder / f"{stem}.toml").write_text(TOML.format(eye=vec(EYE), at=vec(AT), strategy=strategy,
                                                         ne=ne, nb=nb, extra=extra))


if __name__ == "__main__":
    write()
