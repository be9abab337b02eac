"""The scene's record layouts (host/clrender/runtime/records.py): the
generated OpenCL accessors and the host's reader read back, field by field,
what Record.pack wrote; a declaration that does not fit is refused; and no
kernel file reads a record buffer but through the accessors."""

import re
from pathlib import Path
from types import SimpleNamespace

import numpy as np
import pyopencl as cl
import pytest

import cltest
from clrender.errors import ClrenderError
from clrender.runtime.kernel_args import SCENE
from clrender.runtime.records import RECORDS, Field, Record

KERNELS = Path(__file__).resolve().parents[1] / "cl_kernels"
COUNT = 5          # records of each kind in a test buffer


def random_columns(record, rng):
    """Distinct values for every field of COUNT records (ints and bools
    too, so that a swapped row or component shows)."""
    draw = {"float3": lambda: rng.uniform(-10.0, 10.0, (COUNT, 3)).astype(np.float32),
            "point": lambda: rng.uniform(-10.0, 10.0, (COUNT, 3)).astype(np.float32),
            "float": lambda: rng.uniform(-10.0, 10.0, COUNT).astype(np.float32),
            "int": lambda: rng.integers(-1000, 1000, COUNT).astype(np.int32),
            "bool": lambda: rng.integers(0, 2, COUNT).astype(np.int32)}
    return {field.name: draw[field.type]() for field in record.fields}


def read_kernel(record):
    """t_<record>: every field of record i through its accessor, one float4
    each (a float3 in xyz, a scalar converted to float in x)."""
    index = f"{record.rows_macro} * i" if record.addressed == "offset" else "i"
    lines = [f"__kernel void t_{record.name}(SCENE_PARAMS, __global float4* out)", "{",
             "    Scene sc = make_scene(SCENE_ARGS);", "    const Scene* s = &sc;", "    int i = get_global_id(0);"]
    for k, field in enumerate(record.fields):
        call = f"{record.name}_{field.name}(s, {index})"
        value = f"(float4)({call}, 0.0f)" if field.width == 3 else f"(float4)((float)({call}), 0.0f, 0.0f, 0.0f)"
        lines.append(f"    out[{len(record.fields)} * i + {k}] = {value};")
    return "\n".join(lines + ["}"])


def scene_with(record, packed):
    """Scene arguments whose buffer `record.buffer` is `packed`, the others one zero element."""
    arrays = {p.name: np.zeros(4, np.float32 if "float" in p.type else np.int32) for p in SCENE if p.is_buffer}
    arrays[record.buffer] = packed
    return SimpleNamespace(**arrays, num_emitters=COUNT)


@pytest.mark.parametrize("record", RECORDS, ids=[r.name for r in RECORDS])
def test_the_accessors_read_what_pack_wrote(record):
    columns = random_columns(record, np.random.default_rng(len(record.name)))
    packed = record.pack(COUNT, **columns)
    program, context, queue = cltest.build(["common.h"], "\n\n".join(read_kernel(r) for r in RECORDS))
    out = np.zeros((COUNT * len(record.fields), 4), np.float32)
    out_buf = cl.Buffer(context, cl.mem_flags.WRITE_ONLY, out.nbytes)
    cl.Kernel(program, f"t_{record.name}")(queue, (COUNT,), None, *cltest.scene_args(context, scene_with(record, packed)),
                                           out_buf)
    cl.enqueue_copy(queue, out, out_buf)
    out = out.reshape(COUNT, len(record.fields), 4)
    at = {"at": record.stride * np.arange(COUNT)} if record.addressed == "offset" else {}
    for k, field in enumerate(record.fields):
        want = columns[field.name]
        if field.type == "bool":
            want = want != 0
        got = out[:, k, :3] if field.width == 3 else out[:, k, 0]
        np.testing.assert_array_equal(got, want.astype(np.float32), err_msg=f"{record.name}_{field.name}")
        host = record.column(packed, field.name, **at)
        np.testing.assert_array_equal(host != 0 if field.type == "bool" else host, want,
                                      err_msg=f"{record.name}.column({field.name!r})")


def test_a_declaration_that_does_not_fit_is_refused():
    with pytest.raises(ValueError, match="does not fit"):
        Record("bad", "materials", ((Field("a", "float", ""), Field("b", "float3", "")),))
    with pytest.raises(ValueError, match="does not fit"):
        Record("bad", "materials", ((Field("a", "float3", ""), Field("b", "float", ""), Field("c", "float", "")),))
    with pytest.raises(ValueError, match="does not fit"):
        Record("bad", "materials", ((Field("a", "float", ""),), (Field("a", "int", ""),)))
    record = RECORDS[0]
    columns = random_columns(record, np.random.default_rng(1))
    columns.pop(record.fields[0].name)
    with pytest.raises(ClrenderError, match="expected"):
        record.pack(COUNT, **columns)


def test_kernels_read_records_only_through_their_accessors():
    """The layout lives in records.py alone: no kernel file indexes a record buffer."""
    buffers = sorted({record.buffer for record in RECORDS})
    raw = re.compile(r"(?:->|\.)(?:" + "|".join(buffers) + r")\s*\[")
    found = [f"{path.relative_to(KERNELS)}:{n}: {line.strip()}"
             for path in sorted(KERNELS.rglob("*")) if path.suffix in (".cl", ".h")
             for n, line in enumerate(path.read_text().splitlines(), 1) if raw.search(line)]
    assert not found, "\n".join(found)


def test_a_kind_s_own_fields_are_zero_in_other_kinds_emitters(monkeypatch):
    """Each kind's fields in the emitter record, of every type, hold its
    emitters' values and 0 in the others' (a scene with sphere and mesh
    lights, and a made-up kind with a float3 field that no emitter has)."""
    from clrender import emitter_kinds
    from clrender.runtime import device_scene, records
    from clrender.scene.loader import load_description
    from conftest import SCENES
    extra = emitter_kinds.EmitterKind("extra", "HAS_EXTRA_EMITTERS", "", (), (
        (emitter_kinds.KindField("extra_axis", "float3", ""), emitter_kinds.KindField("extra_size", "float", "")),),
        lambda positions: None)
    kinds = emitter_kinds.KINDS[:1] + (extra,) + emitter_kinds.KINDS[1:]
    monkeypatch.setattr(emitter_kinds, "KINDS", kinds)
    monkeypatch.setattr(records, "KINDS", kinds)
    monkeypatch.setattr(device_scene, "KINDS", kinds)
    emitter = records._emitter_record()
    monkeypatch.setattr(device_scene, "EMITTER", emitter)
    desc = load_description(SCENES / "mis" / "mis.toml", warn=False)
    assert {e.kind for e in desc.emitters} == {"sphere", "mesh"}
    packed = device_scene.emitter_records(desc, device_scene.camera_relative(desc))
    assert not emitter.column(packed, "extra_axis").any() and not emitter.column(packed, "extra_size").any()
    radius = emitter.column(packed, "sphere_radius")
    for i, e in enumerate(desc.emitters):
        assert (radius[i] > 0) == e.is_sphere
