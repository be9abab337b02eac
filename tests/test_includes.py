"""The one #include expander (host/clrender/runtime/includes.py) of the OpenCL
kernels and the GLSL shaders: once-only expansion, paths relative to the
including file, #include_if, missing files, and line markers that lead every
line back to its file and line (read back by a model of #line, and by the
OpenCL compiler's own error message)."""

import re

import pytest

from clrender.errors import ClrenderError
from clrender.runtime import opencl
from clrender.runtime.includes import Expander


def write(root, files):
    for name, text in files.items():
        path = root / name
        path.parent.mkdir(parents=True, exist_ok=True)
        path.write_text(text)


TREE = {
    "main.cl": '// main 1\n#include "shared/b.h"\n#include "shared/c.h"\n// main 4\n',
    "shared/b.h": '// b 1\n#include "c.h"  // relative to shared/\n// b 3\n',
    "shared/c.h": "// c 1\n// c 2\n",
    "other.cl": '#include "shared/c.h"\n// other 2\n',
}


def resolve_lines(lines, language, files):
    """(file, line) of every non-directive line, by the #line rule both
    compilers follow: the line after `#line L F` is line L of F (GLSL names F
    by its source-string number)."""
    where = []
    current, number = None, None
    for line in lines:
        match = re.match(r'#line (\d+) (?:"([^"]+)"|(\d+))$', line)
        if match:
            number = int(match.group(1))
            current = match.group(2) if language == "opencl" else files[int(match.group(3))]
            continue
        where.append((current, number, line))
        number += 1
    return where


@pytest.mark.parametrize("language", ["opencl", "glsl"])
def test_once_only_relative_and_line_markers(tmp_path, language):
    write(tmp_path, TREE)
    expander = Expander(tmp_path, language)
    lines = expander.expand("main.cl") + expander.expand("other.cl")
    assert expander.files == ["main.cl", "shared/b.h", "shared/c.h", "other.cl"]
    text = "\n".join(lines)
    assert text.count("// c 1") == 1 and "#include" not in text
    resolved = resolve_lines(lines, language, expander.files)
    assert [line for _, _, line in resolved] == [
        "// main 1", "// b 1", "// c 1", "// c 2", "// b 3", "// main 4", "// other 2"]
    for name, number, line in resolved:
        assert (tmp_path / name).read_text().splitlines()[number - 1] == line


def test_include_if_and_missing_files(tmp_path):
    write(tmp_path, {"a.glsl": '#include_if PHONG_LOBE "b.glsl"\nbody\n', "b.glsl": "glossy\n",
                     "bad.cl": '// 1\n#include "nowhere.h"\n'})
    assert "glossy" not in Expander(tmp_path, "glsl").expand("a.glsl")
    assert "glossy" in Expander(tmp_path, "glsl", {"PHONG_LOBE": 1}).expand("a.glsl")
    with pytest.raises(ClrenderError) as info:
        Expander(tmp_path, "opencl").expand("bad.cl")
    assert "nowhere.h" in str(info.value) and "bad.cl" in str(info.value)


@pytest.mark.parametrize("defines, taken", [
    ({}, False), ({"PHONG_LOBE": 1}, True), ({"PHONG_LOBE": 1, "GLOSSY_LTC": 1}, False), ({"GLOSSY_LTC": 1}, False)])
def test_include_if_conditions_join_defined_and_undefined_names(tmp_path, defines, taken):
    write(tmp_path, {"a.cl": '#include_if PHONG_LOBE && !GLOSSY_LTC "b.cl"  // why\nbody\n', "b.cl": "phong\n"})
    assert ("phong" in Expander(tmp_path, "opencl", defines).expand("a.cl")) == taken


def test_opencl_build_error_names_the_included_file_and_line(tmp_path):
    write(tmp_path, {"kernel.cl": '#include "shared/broken.h"\n__kernel void k(void) { f(); }\n',
                     "shared/broken.h": "// fine\n// fine\nvoid f(void) { undefined_call(); }\n"})
    source = "\n".join(Expander(tmp_path, "opencl").expand("kernel.cl")) + "\n"
    context, _ = opencl.get_context()
    with pytest.raises(ClrenderError) as info:
        opencl.build_program(context, source, "test")
    assert "shared/broken.h:3" in info.value.build_log


def test_a_list_may_name_an_included_file():
    """polygon_phong.cl includes polygon.cl: named again, each formula is
    still compiled once."""
    source = opencl.assemble(["common.h", "polygon.cl", "polygon_phong.cl"], {})
    for definition in ("float triangle_form_factor(", "float polygon_edge_sum(",
                       "float triangle_phong_moment(", "__constant float3 RADON_NODES["):
        assert source.count(definition) == 1, definition


def test_an_assembled_program_follows_its_files(tmp_path, monkeypatch):
    """opencl.assemble keeps what it assembled, and assembles again once a
    file of the program changed (an edit, a generated header's text)."""
    write(tmp_path, TREE)
    monkeypatch.setattr(opencl, "source_dir", lambda name: tmp_path)
    monkeypatch.setattr(opencl, "_assembled", {})
    first = opencl.assemble("main.cl", {})
    assert "// c 2" in first and opencl.assemble("main.cl", {}) == first
    (tmp_path / "shared" / "c.h").write_text("// c 1\n// c two, edited\n")
    assert "// c two, edited" in opencl.assemble("main.cl", {})
    assert opencl.assemble("main.cl", {"HAS_PHONG": 1}) != opencl.assemble("main.cl", {})
