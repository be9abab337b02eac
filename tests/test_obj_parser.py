"""read_obj's bulk parse gives the per-line reader's result exactly, and bad
input still gets the per-line reader's one-line error."""

import numpy as np
import pytest

from clrender.errors import ClrenderError
from clrender.scene import obj as obj_module
from clrender.scene.obj import NotBulk, parse_bulk, parse_lines, read_obj

MTL = "newmtl red\nKd 0.8 0.1 0.1\nnewmtl lamp\nKe 4 4 4\n"

HEADER = """# exported by hand
mtllib m.mtl

v 0 0 0
v 1 0 0
v 1 1 0
v 0 1 0
v 0.5 1.5 0
vn 0 0 1
vn 0 0 -1
vt 0.5 0.5
"""

VALID = {
    "objects and materials": HEADER + "o a\nusemtl red\nf 1 2 3\nf 1 3 4\no b\nusemtl lamp\nf 1//1 2//1 3//2\n",
    "groups": HEADER + "g one\nf 1 2 3\ng two\ng three\nusemtl red\nf 2 3 4\ng\nf 1 2 4\n",
    "quads and n-gons": HEADER + "o q\nf 1 2 3 4\nf 1 2 3 4 5\nf 1 2 3\n",
    "all quads": HEADER + "o q\nf 1 2 3 4\nf 4 3 2 1\n",
    "v//vn": HEADER + "o n\nf 1//1 2//1 3//1\nf 1//2 3//2 4//2\n",
    "v/vt/vn": HEADER + "o n\nf 1/1/1 2/1/1 3/1/2 4/1/2\n",
    "v/vt": HEADER + "o t\nf 1/1 2/1 3/1\n",
    "mixed corner forms": HEADER + "o m\nf 1 2//1 3/1/2 4/1 5/1/\n",
    "corners with more parts": HEADER + "o m\nf 1//1//2 2/1/2/1 3/1/1/ 4//\n",
    "negative indices": HEADER + "o neg\nf -5 -4 -3\nv 2 2 2\nvn 1 0 0\nf -1//-1 -2//-3 -3//-1\n",
    "comments blanks and spaces": HEADER + "\n  \n# c\no c   \nf 1 2 3   # tri\n\tf 1 2 4\nv 3 3 3 # top\n\n",
    "objects without faces": HEADER + "o empty\no full\nf 1 2 3\no trailing\n",
    "face before any object": HEADER + "usemtl red\nf 1 2 3\no later\nf 2 3 4\n",
    "first face without material": HEADER + "o x\nf 1 2 3\nusemtl red\nf 2 3 4\n",
    "extra vertex numbers": "v 0 0 0 1 0 0\nv 1 0 0 1 0 0\nv 0 1 0 1 0 0\nf 1 2 3\n",
    "other tags": HEADER + "s 1\nl 1 2\no x\ns off\nf 1 2 3\n",
    "crlf": (HEADER + "o x\nf 1//1 2//1 3//1\n").replace("\n", "\r\n"),
    "underscore and plus numbers": "v 1_0 +2 3e0\nv 0 0 0\nv 0 1 0\nf +1 2 0_3\n",
    "no faces": HEADER,
    "empty": "",
}

# Valid forms that the bulk reader leaves to parse_lines: an indented face,
# numbers with "_" (float() and int() read them, numpy does not).
LEFT_TO_PER_LINE = ("comments blanks and spaces", "underscore and plus numbers")

BAD = {
    "face index out of range": HEADER + "o x\nf 1 2 9\n",
    "face index zero": HEADER + "o x\nf 0 1 2\n",
    "normal out of range": HEADER + "o x\nf 1//3 2//1 3//1\n",
    "face before its vertex": "v 0 0 0\nv 1 0 0\nf 1 2 3\nv 0 1 0\n",
    "nan vertex": HEADER + "v nan 0 0\n",
    "inf normal": HEADER + "vn inf 0 0\n",
    "too few numbers": HEADER + "v 1 2\no x\nf 1 2 3\n",
    "bad number": HEADER + "v 1 2 x\n",
    "two-corner face": HEADER + "f 1 2\n",
    "bad corner": HEADER + "f 1 2 a\n",
    "corner without position": HEADER + "f 1 2 /3/1\n",
    "glued numbers": HEADER + "v 1-2 3 4\n",
    "glued indices": HEADER + "f 1-2 3 4\n",
    "glued normal indices": HEADER + "f 1//1-2 2//1 3//1\n",
    "lone carriage return": HEADER + "v 1 2\r3\n",
    "huge index": HEADER + "f 1 2 99999999999999999999\n",
    "first error wins": HEADER + "f 1 2 9\nv nan 0 0\n",
    "indented bad face": HEADER + "  f 1 2 9\n",
}


def write(tmp_path, text):
    (tmp_path / "m.mtl").write_text(MTL)
    path = tmp_path / "s.obj"
    path.write_bytes(text.encode())
    return path


def assert_same(a, b):
    assert a.path == b.path
    assert a.materials == b.materials
    assert [(s.name, s.material) for s in a.shapes] == [(s.name, s.material) for s in b.shapes]
    for x, y in zip(a.shapes, b.shapes):
        for u, v in ((x.positions, y.positions), (x.normals, y.normals)):
            assert u.dtype == v.dtype and u.shape == v.shape
            assert np.array_equal(u, v)
            assert np.array_equal(np.signbit(u), np.signbit(v))


@pytest.mark.parametrize("case", sorted(VALID))
def test_bulk_equals_per_line(tmp_path, monkeypatch, case):
    monkeypatch.setattr(obj_module, "_SCAN_PIECE", 3)     # lines and CRLFs across the scan's pieces
    path = write(tmp_path, VALID[case])
    text = path.read_text()
    expected = parse_lines(path, text)
    if case in LEFT_TO_PER_LINE:
        with pytest.raises(NotBulk):
            parse_bulk(path, path.read_bytes())
    else:
        assert_same(parse_bulk(path, path.read_bytes()), expected)
    assert_same(read_obj(path), expected)


def test_cases_cover_the_semantics(tmp_path):
    """A few expectations of the per-line reader that the cases rely on."""
    obj = read_obj(write(tmp_path, VALID["groups"]))
    assert [(s.name, s.material) for s in obj.shapes] == [("one", None), ("three", "red"), ("shape2", "red")]
    obj = read_obj(write(tmp_path, VALID["quads and n-gons"]))
    assert len(obj.shapes[0].positions) == 2 + 3 + 1
    obj = read_obj(write(tmp_path, VALID["first face without material"]))
    assert obj.shapes[0].material == "red"


@pytest.mark.parametrize("case", sorted(BAD))
def test_bad_input_same_error(tmp_path, case):
    path = write(tmp_path, BAD[case])
    with pytest.raises(NotBulk):
        parse_bulk(path, path.read_bytes())
    with pytest.raises(ClrenderError) as expected:
        parse_lines(path, path.read_text())
    with pytest.raises(ClrenderError) as got:
        read_obj(path)
    assert str(got.value) == str(expected.value)
    assert str(path) in str(got.value) and "line " in str(got.value) and "\n" not in str(got.value)


def test_random_meshes(tmp_path, monkeypatch):
    """Random meshes, the face lines read a few at a time (as a big file's are)."""
    monkeypatch.setattr(obj_module, "_FACE_LINES_PER_CHUNK", 7)
    rng = np.random.default_rng(7)
    for trial in range(5):
        out = []
        nv = nn = 0
        for obj in range(3):
            out.append(f"o obj{obj}\nusemtl {'red' if obj % 2 else 'lamp'}\n")
            for _ in range(20):
                out.append("v %r %r %r\n" % tuple(rng.normal(size=3).tolist()))
                out.append("vn %r %r %r\n" % tuple(rng.normal(size=3).tolist()))
                nv += 1
                nn += 1
            for _ in range(30):
                k = int(rng.integers(3, 7))
                vs = rng.integers(1, nv + 1, k)
                ns = rng.integers(1, nn + 1, k)
                form = ["%d//%d", "%d/1/%d"][trial % 2]
                out.append("f " + " ".join(form % (v, n) if trial < 4 else f"{v - nv - 1}//{n}"
                                           for v, n in zip(vs, ns)) + "\n")
        path = write(tmp_path, "".join(out))
        text = path.read_text()
        assert_same(parse_bulk(path, path.read_bytes()), parse_lines(path, text))
