"""The scene cache (accel/scene_cache.py): a second HostArrays of the same
geometry reads the BVH and the triangle arrays from disk, equal to a build
in every array and aligned for the device buffers; a file that is short,
long, or has any byte changed is rebuilt and written again;
CLRENDER_SCENE_CACHE=0 neither reads nor writes.  Each test has its own
cache folder (CLRENDER_CACHE) and caches every scene, however small."""

import json

import numpy as np
import pytest

from clrender.accel import scene_cache
from clrender.io import cache_file
from clrender.user_cache import SCENE_CACHE_ENV
from clrender.runtime import device_scene
from clrender.runtime.device_scene import HostArrays
from clrender.scene.loader import load_description

from conftest import SCENES, counted, fresh_scene_cache

SCENE = SCENES / "mis" / "mis.toml"


@pytest.fixture
def builds(tmp_path, monkeypatch):
    """The number of BVH builds so far, in a fresh cache folder."""
    fresh_scene_cache(monkeypatch, tmp_path)
    monkeypatch.setattr(scene_cache, "MIN_TRIANGLES", 0)
    return counted(monkeypatch, device_scene, "build_bvh")


def arrays_of(arrays):
    return {k: v for k, v in vars(arrays).items() if isinstance(v, np.ndarray)}


def assert_same_arrays(a, b):
    a, b = arrays_of(a), arrays_of(b)
    assert a.keys() == b.keys()
    for k in a:
        assert a[k].dtype == b[k].dtype and a[k].shape == b[k].shape, k
        np.testing.assert_array_equal(a[k].view(np.uint8), b[k].view(np.uint8), err_msg=k)


def cache_files(tmp_path):
    cache_file.wait_for_writes()
    return sorted((tmp_path / "cache" / "scene").glob("*.bvh"))


def test_second_load_reads_the_cache(builds, tmp_path, monkeypatch):
    desc = load_description(SCENE, warn=False)
    first = HostArrays(desc)
    assert builds[0] == 1 and len(cache_files(tmp_path)) == 1
    second = HostArrays(load_description(SCENE, warn=False))
    assert builds[0] == 1
    # second's arrays are the file, mapped: the file replaced by other
    # arrays (every writer replaces a file whole), they stay as read.
    (path,) = cache_files(tmp_path)
    scene_cache.write(path, bytes(32), {name: np.zeros_like(getattr(first, name)) for name in scene_cache.layout(0, 0)})
    cache_file.wait_for_writes()
    assert not cache_file.read(path, bytes(32))[0]["tri_verts"].any()
    monkeypatch.setenv(SCENE_CACHE_ENV, "0")
    built = HostArrays(desc)
    assert builds[0] == 2
    assert_same_arrays(first, built)
    assert_same_arrays(second, built)


def test_arrays_are_aligned(builds):
    """DeviceScene makes its buffers over 128-byte aligned arrays without a
    copy: those read from a file, and the gathered corners and normals of a build."""
    desc = load_description(SCENE, warn=False)
    built, read = HostArrays(desc), HostArrays(desc)
    assert builds[0] == 1
    for name in scene_cache.layout(0, 0):
        assert getattr(read, name).ctypes.data % cache_file.ALIGN == 0, name
    for name in ("tri_verts", "tri_normals"):
        assert getattr(built, name).ctypes.data % cache_file.ALIGN == 0, name


def test_other_geometry_or_camera_is_another_file(builds, tmp_path):
    first = HostArrays(load_description(SCENE, warn=False))
    # The BVH is built camera-relative: another eye is other input.
    HostArrays(load_description(SCENE, {"camera.eye": [0.0, 2.6, 10.0]}, warn=False))
    assert builds[0] == 2 and len(cache_files(tmp_path)) == 2
    # The file holds the normals too: other normals on the same corners are another file.
    desc = load_description(SCENE, warn=False)
    desc.geometry.vertex_normals = -desc.geometry.vertex_normals      # every corner has a `vn`
    flipped = HostArrays(desc)
    assert builds[0] == 3 and len(cache_files(tmp_path)) == 3
    assert np.array_equal(flipped.tri_normals[:, :3], -first.tri_normals[:, :3])


def damaged(data):
    """Ways a file can differ from what was written: cut short anywhere, a
    byte more, one byte changed in the prefix, the header, the padding or
    the first or last byte of each array."""
    prefix = cache_file.PREFIX_BYTES
    header_end = prefix + int(np.frombuffer(data[prefix - 8:prefix], dtype="<u8")[0])
    body = -(-header_end // cache_file.ALIGN) * cache_file.ALIGN
    table = json.loads(data[prefix:header_end])["arrays"]
    assert {name for name, *_ in table} == set(scene_cache.layout(0, 0))
    arrays = {}
    for name, dtype, shape, offset in table:
        size = np.dtype(dtype).itemsize * int(np.prod(shape))
        arrays[f"first byte of {name}"], arrays[f"last byte of {name}"] = body + offset, body + offset + size - 1
    yield "empty", b""
    yield "in the prefix", data[:prefix // 2]
    yield "short by a byte", data[:-1]
    yield "a byte more", data + b"\0"
    places = {"magic": 0, "key": len(cache_file.MAGIC), "header length": prefix - 1, "header": prefix,
              "header end": header_end - 1, "padding": header_end, "middle": len(data) // 2, "end": len(data) - 1}
    for what, at in {**places, **arrays}.items():
        changed = bytearray(data)
        changed[at] ^= 0x01
        yield f"{what} (byte {at}) changed", bytes(changed)


# The check and the digest are made of pieces: also of many, not at array boundaries.
@pytest.mark.parametrize("piece", [cache_file.PIECE, 1000])
def test_damaged_file_is_rebuilt_never_used(builds, tmp_path, monkeypatch, piece):
    monkeypatch.setattr(cache_file, "PIECE", piece)
    desc = load_description(SCENE, warn=False)
    good = HostArrays(desc)
    (path,) = cache_files(tmp_path)
    data = path.read_bytes()
    for n, (what, bad) in enumerate(damaged(data), start=2):
        path.write_bytes(bad)
        again = HostArrays(desc)
        assert builds[0] == n, what
        assert_same_arrays(good, again)
        cache_file.wait_for_writes()
        assert path.read_bytes() == data, what        # written again, whole


def test_switched_off_neither_reads_nor_writes(builds, tmp_path, monkeypatch):
    monkeypatch.setenv(SCENE_CACHE_ENV, "0")
    desc = load_description(SCENE, warn=False)
    HostArrays(desc)
    HostArrays(desc)
    assert builds[0] == 2 and not cache_files(tmp_path)


def test_unwritable_cache_still_builds(builds, tmp_path, monkeypatch):
    blocker = tmp_path / "file"
    blocker.write_text("not a folder")
    monkeypatch.setenv("CLRENDER_CACHE", str(blocker))
    desc = load_description(SCENE, warn=False)
    monkeypatch.setenv(SCENE_CACHE_ENV, "0")
    built = HostArrays(desc)
    monkeypatch.delenv(SCENE_CACHE_ENV)
    assert_same_arrays(HostArrays(desc), built)
    assert builds[0] == 2


def test_small_scenes_are_not_cached(builds, tmp_path, monkeypatch):
    monkeypatch.setattr(scene_cache, "MIN_TRIANGLES", 10 ** 9)
    HostArrays(load_description(SCENE, warn=False))
    assert builds[0] == 1 and not cache_files(tmp_path)
