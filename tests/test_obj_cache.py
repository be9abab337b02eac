"""The parsed-OBJ cache (scene/obj_cache.py): a second read of the same bytes
comes from disk and equals the per-line reader's result; a damaged file is
parsed again and written again, never used; an edited .mtl is seen;
CLRENDER_SCENE_CACHE=0 neither reads nor writes.  Each test has its own
cache folder and caches every file, however small."""

import pytest

from clrender.io import cache_file
from clrender.scene import obj, obj_cache
from clrender.user_cache import SCENE_CACHE_ENV

from conftest import counted, fresh_scene_cache
from test_obj_parser import HEADER, MTL, assert_same, write

TEXT = HEADER + "o a\nusemtl red\nf 1 2 3 4\no b\nusemtl lamp\nf 1//1 2//1 3//2\nf -1 -2 -3\n"


@pytest.fixture
def parses(tmp_path, monkeypatch):
    """The number of bulk parses so far, in a fresh cache folder."""
    fresh_scene_cache(monkeypatch, tmp_path)
    monkeypatch.setattr(obj_cache, "MIN_BYTES", 0)
    return counted(monkeypatch, obj, "bulk_tables")


def cache_files(tmp_path):
    cache_file.wait_for_writes()
    return sorted((tmp_path / "cache" / "scene").glob("*.obj"))


def test_second_read_comes_from_the_cache(parses, tmp_path):
    path = write(tmp_path, TEXT)
    expected = obj.parse_lines(path, path.read_text())
    assert_same(obj.read_obj(path), expected)
    assert parses[0] == 1 and len(cache_files(tmp_path)) == 1
    assert_same(obj.read_obj(path), expected)
    assert parses[0] == 1


def test_other_bytes_are_another_file(parses, tmp_path):
    obj.read_obj(write(tmp_path, TEXT))
    obj.read_obj(write(tmp_path, TEXT.replace("v 1 1 0", "v 1 1 0.5")))
    assert parses[0] == 2 and len(cache_files(tmp_path)) == 2


def test_an_edited_material_library_is_seen(parses, tmp_path):
    path = write(tmp_path, TEXT)
    obj.read_obj(path)
    (tmp_path / "m.mtl").write_text(MTL.replace("Kd 0.8 0.1 0.1", "Kd 0.1 0.8 0.1"))
    again = obj.read_obj(path)
    assert parses[0] == 1 and again.materials["red"].kd == (0.1, 0.8, 0.1)


def test_damaged_file_is_parsed_again_never_used(parses, tmp_path):
    path = write(tmp_path, TEXT)
    expected = obj.parse_lines(path, path.read_text())
    obj.read_obj(path)
    (cached,) = cache_files(tmp_path)
    data = cached.read_bytes()
    cuts = {"empty": b"", "short by a byte": data[:-1], "a byte more": data + b"\0"}
    for at in range(0, len(data), 7):
        changed = bytearray(data)
        changed[at] ^= 0x01
        cuts[f"byte {at} changed"] = bytes(changed)
    for n, (what, bad) in enumerate(cuts.items(), start=2):
        cached.write_bytes(bad)
        assert_same(obj.read_obj(path), expected)
        assert parses[0] == n, what
        cache_file.wait_for_writes()
        assert cached.read_bytes() == data, what        # written again, whole


def test_switched_off_neither_reads_nor_writes(parses, tmp_path, monkeypatch):
    monkeypatch.setenv(SCENE_CACHE_ENV, "0")
    path = write(tmp_path, TEXT)
    obj.read_obj(path)
    obj.read_obj(path)
    assert parses[0] == 2 and not cache_files(tmp_path)


def test_small_files_are_not_cached(parses, tmp_path, monkeypatch):
    monkeypatch.setattr(obj_cache, "MIN_BYTES", 10 ** 9)
    obj.read_obj(write(tmp_path, TEXT))
    assert parses[0] == 1 and not cache_files(tmp_path)
