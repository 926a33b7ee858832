"""The actuator's memory path: mjModel/mjData offsets from ``mujoco.introspect``, cross-checked
against the bindings (and a C compiler where one is installed), no read outside a struct,
and a clear error on a MuJoCo whose layout differs."""
import ctypes
import dataclasses
import inspect
import shutil
import subprocess
from pathlib import Path

import mujoco
import pytest
from mujoco.introspect import ast_nodes, structs

from sma_mujoco.bundle import callbacks, kernel, mjcf, params, readout
from sma_mujoco.bundle import mjlayout as _mjlayout
from sma_mujoco.bundle.mjlayout import UnsupportedMuJoCoError
from sma_mujoco.testbed import build


@pytest.fixture(scope="module")
def layouts():
    return _mjlayout.struct_layouts()


def test_offsets_match_bindings(layouts):
    checked = _mjlayout.verify(layouts, tuple(callbacks._MODEL_FIELDS), tuple(callbacks._DATA_FIELDS))
    # not only the callbacks' fields: every size, option and non-empty array of the probes,
    # up to the last member of each struct
    assert set(callbacks._MODEL_FIELDS) <= set(checked["mjModel"])
    assert set(callbacks._DATA_FIELDS) <= set(checked["mjData"])
    assert len(checked["mjModel"]) > 300 and len(checked["mjData"]) > 100
    assert checked["mjModel"][-1] == "signature" and checked["mjData"][-1] == "signature"
    # and on a real SMA model: the values the callbacks will read are the bindings' ones
    model, _ = build(wires=3)
    data = mujoco.MjData(model)
    m_raw = _mjlayout.struct_bytes(model, layouts["mjModel"])
    d_raw = _mjlayout.struct_bytes(data, layouts["mjData"])
    assert _mjlayout.read_field(m_raw, layouts["mjModel"], "nuser_actuator") == model.nuser_actuator
    assert _mjlayout.read_field(m_raw, layouts["mjModel"], "opt.timestep") == model.opt.timestep
    for name in ("actuator_user", "actuator_actadr", "numeric_data"):
        assert _mjlayout.read_field(m_raw, layouts["mjModel"], name) == getattr(model, name).ctypes.data, name
    for name in callbacks._DATA_FIELDS:
        assert _mjlayout.read_field(d_raw, layouts["mjData"], name) == getattr(data, name).ctypes.data, name


def test_callbacks_read_the_declared_types(layouts):
    fields = callbacks._callback_fields()
    assert set(fields) == set(callbacks._MODEL_FIELDS) | set(callbacks._DATA_FIELDS)
    assert fields["nuser_actuator"][0].size == 8          # mjtSize, read as int64
    assert fields["actuator_actadr"][0].base_size == 4     # int*, read as int32
    for name in ("act", "act_dot", "ctrl", "actuator_length", "actuator_user", "numeric_data"):
        assert fields[name][0].base == "double", name


def test_no_read_outside_struct(layouts):
    for name, (f, size) in callbacks._callback_fields().items():
        assert 0 <= f.offset and f.offset + f.size <= size, name
    for struct in ("mjModel", "mjData"):
        layout = layouts[struct]
        assert layout.size == ctypes.sizeof(layout.cstruct)
        for f in layout.fields.values():
            assert 0 <= f.offset and f.offset + f.size <= layout.size, (struct, f.name)
    # the cross-check copies exactly sizeof(struct) bytes, and refuses a field beyond it
    model = mujoco.MjModel.from_xml_string(_mjlayout.probe_xml(37, 0.001, 0))
    raw = _mjlayout.struct_bytes(model, layouts["mjModel"])
    assert len(raw) == layouts["mjModel"].size
    beyond = dict(layouts["mjModel"].fields)
    beyond["nq"] = dataclasses.replace(beyond["nq"], offset=layouts["mjModel"].size)
    with pytest.raises(UnsupportedMuJoCoError, match="outside sizeof"):
        _mjlayout.read_field(raw, dataclasses.replace(layouts["mjModel"], fields=beyond), "nq")
    # the actuator itself never touches raw memory from the bindings' addresses (only the cross-check does)
    for module in (params, kernel, callbacks, mjcf, readout):
        source = inspect.getsource(module)
        assert "_address" not in source and "from_address" not in source, module.__name__


def test_mismatching_layout_fails_with_a_clear_message(layouts):
    # a MuJoCo whose mjData has one more pointer before act: every later field moves by 8
    shifted = {n: dataclasses.replace(f, offset=f.offset - 8) if f.offset >= layouts["mjData"]["act"].offset
               else f for n, f in layouts["mjData"].fields.items()}
    wrong = dict(layouts, mjData=dataclasses.replace(layouts["mjData"], fields=shifted))
    with pytest.raises(UnsupportedMuJoCoError, match=r"does not match the struct layout mujoco\.introspect "
                                                     r"describes.*mjData\.act .*mujoco>=4,<5"):
        _mjlayout.verify(wrong, (), ("act",))


def test_mixed_installation_fails_with_a_clear_message(layouts, monkeypatch):
    monkeypatch.setattr(mujoco, "mj_version", lambda: 3003007)
    with pytest.raises(UnsupportedMuJoCoError, match="built from the headers of version .* but the library is 3003007"):
        _mjlayout.verify(layouts)


def test_unexpected_field_type_fails_with_a_clear_message(monkeypatch):
    monkeypatch.setitem(callbacks._MODEL_FIELDS, "nuser_actuator", "int")
    with pytest.raises(UnsupportedMuJoCoError, match=r"mjModel\.nuser_actuator is int64_t .* read it as int"):
        callbacks._callback_fields()


def test_undescribed_member_fails_with_a_clear_message():
    """A struct description this layout cannot lay out names the member, before anything is built."""
    def with_act(new_type):
        data = structs.STRUCTS["mjData"]
        fields = [dataclasses.replace(f, type=new_type) if getattr(f, "name", None) == "act" else f
                  for f in data.fields]
        return {**structs.STRUCTS, "mjData": ast_nodes.StructDecl(data.name, data.declname, fields)}

    with pytest.raises(UnsupportedMuJoCoError, match=r"mjData\.act has the type mjtNew, which this layout"):
        _mjlayout.struct_layouts(with_act(ast_nodes.ValueType("mjtNew")))
    union = ast_nodes.AnonymousUnionDecl([structs.STRUCTS["mjData"].fields[0]])
    with pytest.raises(UnsupportedMuJoCoError, match=r"mjData\.act has the type union"):
        _mjlayout.struct_layouts(with_act(union))
    without_data = {k: v for k, v in structs.STRUCTS.items() if k != "mjData"}
    with pytest.raises(UnsupportedMuJoCoError, match="mujoco.introspect describes no mjData"):
        _mjlayout.struct_layouts(without_data)
    # an unknown pointee is only a name: the pointer itself is laid out
    pointer = ast_nodes.PointerType(ast_nodes.ValueType("mjtNew"))
    assert _mjlayout.struct_layouts(with_act(pointer))["mjData"]["act"].ctype == "mjtNew*"


def test_every_member_laid_out_in_order_without_overlap(layouts):
    """One top-level field per member that mujoco.introspect declares, in declaration order,
    pointers where it declares pointers, each after the end of the previous one (C layout),
    and sizeof(struct) the end of the last one rounded up to the struct's alignment."""
    for struct, layout in layouts.items():
        ours = [f for n, f in layout.fields.items() if "." not in n]
        theirs = structs.STRUCTS[struct].fields
        assert [f.name for f in ours] == [f.name for f in theirs], struct
        for f, t in zip(ours, theirs):
            assert f.pointer == isinstance(t.type, ast_nodes.PointerType), (struct, f.name)
            extents = tuple(t.type.extents) if isinstance(t.type, ast_nodes.ArrayType) else ()
            assert f.dims == extents, (struct, f.name)
        for a, b in zip(ours, ours[1:]):
            assert a.offset + a.size <= b.offset, (struct, a.name, b.name)
        alignment = ctypes.alignment(layout.cstruct)
        assert layout.size == -(-(ours[-1].offset + ours[-1].size) // alignment) * alignment, struct


# sizeof(mjModel), sizeof(mjData) of MuJoCo releases on 64-bit Linux (as the C compiler lays them out)
STRUCT_SIZES = {"4.0.1": (5712, 162120), "4.1.0": (5736, 162136)}


@pytest.mark.skipif(mujoco.__version__ not in STRUCT_SIZES, reason="no published sizes for this MuJoCo")
def test_struct_sizes_of_the_installed_mujoco(layouts):
    assert (layouts["mjModel"].size, layouts["mjData"].size) == STRUCT_SIZES[mujoco.__version__]


@pytest.mark.skipif(shutil.which("cc") is None, reason="no C compiler")
def test_offsets_match_the_c_compiler(layouts, tmp_path):
    """offsetof/sizeof of every member (nested ones included) as the platform compiler lays them out."""
    lines = ["#include <stdio.h>", "#include <stddef.h>", "#include <mujoco/mjdata.h>", "int main(void) {"]
    expected = []
    for struct, layout in layouts.items():
        lines.append(f'  printf("%zu\\n", sizeof({struct}));')
        expected.append(layout.size)
        for f in layout.fields.values():
            lines.append(f'  printf("%zu %zu\\n", offsetof({struct}, {f.name}), sizeof((({struct}*)0)->{f.name}));')
            expected.append((f.offset, f.size))
    lines += ["  return 0;", "}"]
    (tmp_path / "layout.c").write_text("\n".join(lines))
    include = Path(mujoco.__file__).resolve().parent / "include"  # the C headers shipped in the wheel
    subprocess.run(["cc", "-std=c11", "-I", str(include), "-o", str(tmp_path / "layout"),
                    str(tmp_path / "layout.c")], check=True)
    out = subprocess.run([str(tmp_path / "layout")], check=True, capture_output=True, text=True).stdout.split("\n")
    got = [int(v) if " " not in v else tuple(map(int, v.split())) for v in out if v]
    assert len(got) == len(expected)
    mismatches = [(e, g) for e, g in zip(expected, got) if e != g]
    assert not mismatches, mismatches[:5]


def test_install_builds_the_callbacks_from_the_layout_offsets(monkeypatch):
    seen = {}
    real = callbacks._build_callbacks

    def spy(off):
        seen.update(off)
        return real(off)

    monkeypatch.setattr(callbacks, "_build_callbacks", spy)
    installed = dict(callbacks._callbacks)
    callbacks._callbacks.clear()
    try:
        callbacks.install()
    finally:
        # put the process's callbacks back (MuJoCo must never keep a pointer to freed code)
        callbacks._callbacks.clear()
        callbacks._callbacks.update(installed)
        if installed:
            callbacks.install()
        else:
            callbacks.uninstall()
    assert seen == {name: f.offset for name, (f, _) in callbacks._callback_fields().items()}
