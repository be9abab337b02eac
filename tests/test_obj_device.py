"""The device reader of a big OBJ file's numbers (scene/obj_device.py,
cl_kernels/obj_numbers.cl) gives float()'s and int()'s values bit for bit
on every form it reads; a file with a form it does not read is rejected
whole and read by numpy, so read_obj still equals the per-line reader."""

import numpy as np
import pytest

from clrender.errors import ClrenderError
from clrender.runtime import opencl
from clrender.scene import obj_device
from clrender.scene.obj import parse_lines, read_obj
from test_obj_parser import BAD, VALID, assert_same, write
from test_packet_widths import crash_at


@pytest.fixture
def device_reads(monkeypatch):
    """Every file on the device; the list says, per read, whether the
    device read the numbers or rejected the file."""
    monkeypatch.setattr(obj_device, "MIN_BYTES", 0)
    outcomes = []
    read = obj_device._on_device

    def recorded(*args):
        try:
            numbers = read(*args)
        except obj_device.Rejected:
            outcomes.append("rejected")
            raise
        outcomes.append("read")
        return numbers

    monkeypatch.setattr(obj_device, "_on_device", recorded)
    return outcomes


def vertex_file(tmp_path, tokens):
    """`v` lines of the tokens, three a line (three lines at least), and a face."""
    tokens = list(tokens) + ["0"] * max(9 - len(tokens), -len(tokens) % 3)
    lines = ["v " + " ".join(tokens[k:k + 3]) for k in range(0, len(tokens), 3)]
    return write(tmp_path, "\n".join(lines) + "\nf 1 2 3\n")


def decimal_tokens(rng):
    """Decimals of forms and sizes inside the exact fast path: at most 15
    significant digits, powers of ten within 10^-22..10^22."""
    tokens = ["%.6f" % x for x in rng.normal(scale=100, size=300)]
    tokens += ["%.9g" % x for x in rng.uniform(-1, 1, 300) * 10.0 ** rng.integers(-8, 9, 300)]
    signed = rng.choice([-1, 1], 300) * rng.uniform(1, 10, 300)
    tokens += ["%.3e" % x for x in signed * 10.0 ** rng.integers(-18, 19, 300)]
    tokens += ["%d" % x for x in rng.integers(-10 ** 12, 10 ** 12, 100)]
    tokens += ["-0", "-0.000000", "0", "+.5", "-.25", "5.", "1E3", "1e+2", "2e-0", "9007199254740992",
               "0.000000000000000000001", "1e22", "1e-22", "00012.5000", "+0.0", "123456789012345e7",
               "1234567.890123456", "0.999999999999999", "9007199.254740992", "123e-21"]
    return tokens


def test_decimals_read_as_float_reads_them(tmp_path, device_reads):
    tokens = decimal_tokens(np.random.default_rng(11))
    obj = read_obj(vertex_file(tmp_path, tokens))
    assert device_reads == ["read"]
    expected = np.array([float(t) for t in tokens] + [0.0] * max(9 - len(tokens), -len(tokens) % 3)).reshape(-1, 3)
    got = obj.positions.reshape(-1, 3)[[0, 1, 2]]        # the face's three corners: v 1, 2, 3
    assert np.array_equal(got.view(np.uint64), expected[:3].view(np.uint64))
    # Every vertex, through the tables the reader made.
    from clrender.scene.obj import bulk_tables
    tables = bulk_tables(obj.path, obj.path.read_bytes())
    assert np.array_equal(tables.positions.view(np.uint64), expected.view(np.uint64))


@pytest.mark.parametrize("token", [
    "9007199254740993",           # 2^53 + 1: more than the fast path holds exactly
    "0.12345678901234567891",     # 20 significant digits
    "1e23", "1e-23", "123e-23",   # beyond the exact powers of ten
    "1e99999", "nan", "inf", "-inf", "1_0", "1e", "1e+", ".", "-", "+", "1.2.3", "0x10", "1..", "e5",
    "1,5", "1-2", "--1",
])
def test_other_decimals_are_read_by_numpy_or_per_line(tmp_path, device_reads, token):
    path = vertex_file(tmp_path, ["1", token, "2"])
    try:
        expected = parse_lines(path, path.read_text())
    except ClrenderError as exc:
        with pytest.raises(ClrenderError) as got:
            read_obj(path)
        assert str(got.value) == str(exc) and "line 1" in str(exc)
    else:
        assert_same(read_obj(path), expected)
    assert device_reads == ["rejected"]


# VALID cases whose numbers and corners the device reads itself; the others
# it rejects (a corner of four parts, a comment after numbers, `1_0`, more
# than three numbers to a `v`) or the bulk reader leaves before it (an
# indented line, no `v` at all).
READ_ON_DEVICE = {"objects and materials", "groups", "quads and n-gons", "all quads", "v//vn", "v/vt/vn",
                  "v/vt", "mixed corner forms", "negative indices", "objects without faces",
                  "face before any object", "first face without material", "other tags", "crlf",
                  "no faces"}


@pytest.mark.parametrize("case", sorted(VALID))
def test_valid_files_read_as_per_line(tmp_path, device_reads, case):
    path = write(tmp_path, VALID[case])
    assert_same(read_obj(path), parse_lines(path, path.read_text()))
    assert (device_reads == ["read"]) == (case in READ_ON_DEVICE), device_reads


@pytest.mark.parametrize("case", sorted(BAD))
def test_bad_files_get_the_per_line_error(tmp_path, device_reads, case):
    path = write(tmp_path, BAD[case])
    with pytest.raises(ClrenderError) as expected:
        parse_lines(path, path.read_text())
    with pytest.raises(ClrenderError) as got:
        read_obj(path)
    assert str(got.value) == str(expected.value)
    assert "read" not in device_reads


def random_mesh(rng, objects=3, vertices=40, faces=60):
    """Objects whose faces (3 to 6 corners, every corner form, negative
    indices in some) may index any vertex defined before them."""
    out, nv, nn = [], 0, 0
    for obj in range(objects):
        out.append(f"o obj{obj}\nusemtl {'red' if obj % 2 else 'lamp'}\n")
        for _ in range(vertices):
            out.append("v %.6f %.6f %.6f\nvn %.5f %.5f %.5f\n" % tuple(rng.normal(size=6)))
            nv, nn = nv + 1, nn + 1
        for face in range(faces):
            k = int(rng.integers(3, 7))
            vs, ns = rng.integers(1, nv + 1, k), rng.integers(1, nn + 1, k)
            form = ["%d", "%d/7", "%d//%d", "%d/3/%d", "-%d//-%d"][face % 5]
            if form.startswith("-"):
                vs, ns = nv + 1 - vs, nn + 1 - ns
            out.append("f " + " ".join(form % ((v, n) if form.count("%d") == 2 else (v,))
                                       for v, n in zip(vs, ns)) + "\n")
    return "".join(out)


def test_random_meshes_read_as_per_line(tmp_path, device_reads):
    rng = np.random.default_rng(5)
    for _ in range(4):
        path = write(tmp_path, random_mesh(rng))
        assert_same(read_obj(path), parse_lines(path, path.read_text()))
    assert device_reads == ["read"] * 4


def test_small_files_are_read_by_numpy(tmp_path, monkeypatch):
    called = []
    monkeypatch.setattr(obj_device, "_on_device", lambda *args: called.append(args))
    path = write(tmp_path, random_mesh(np.random.default_rng(1)))
    assert path.stat().st_size < obj_device.MIN_BYTES
    assert_same(read_obj(path), parse_lines(path, path.read_text()))
    assert called == []


def test_a_compiler_crash_reads_in_numpy(tmp_path, monkeypatch, fresh_builds, capsys):
    opencl.get_context()        # the device chosen (its probe built) before the build crashes
    crash_at(monkeypatch, 1)
    monkeypatch.setattr(obj_device, "MIN_BYTES", 0)
    path = write(tmp_path, random_mesh(np.random.default_rng(2)))
    assert_same(read_obj(path), parse_lines(path, path.read_text()))
    lines = capsys.readouterr().err.strip().splitlines()
    assert len(lines) == 1 and "the OBJ file is read in numpy instead" in lines[0], lines


def test_the_file_is_read_on_the_scene_s_device(monkeypatch):
    """load_scene's device reads the numbers."""
    import clrender
    from clrender.runtime import host_work
    from conftest import SCENES
    monkeypatch.setattr(obj_device, "MIN_BYTES", 0)
    seen = []
    context_and_queue = host_work.context_and_queue
    monkeypatch.setattr(host_work, "context_and_queue", lambda spec: seen.append(spec) or context_and_queue(spec))
    spec = ":".join(map(str, opencl.device_indices(opencl.select_device())))
    clrender.load_scene(SCENES / "star" / "star.toml", device=spec)
    assert seen and set(seen) == {spec}


def test_no_such_device_reads_in_numpy(tmp_path, monkeypatch, capsys):
    monkeypatch.setattr(obj_device, "MIN_BYTES", 0)
    path = write(tmp_path, random_mesh(np.random.default_rng(4)))
    assert_same(read_obj(path, device="no device is named so"), parse_lines(path, path.read_text()))
    lines = capsys.readouterr().err.strip().splitlines()
    assert len(lines) == 1 and "no OpenCL device matches" in lines[0] and "in numpy instead" in lines[0], lines
