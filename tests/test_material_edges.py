"""One material object: parsed where it enters, named apart from the presets when it differs.

The wire is parsed once (a ``--material`` flag, a TOML file, a sweep or explorer config,
an identification artifact) into a ``WireMaterial``; a material that differs from a preset
is filed under ``name-fingerprint`` (``WireMaterial.key``), so it never picks up the
preset's identifications (docs/model.md §7.6).
"""
import dataclasses
import json
import shutil

import pytest

from sma_mujoco import cli, finger
from sma_mujoco.studies import artifacts
from sma_mujoco.wire.materials import (
    DEFAULT_MATERIAL,
    FLEXINOL_150UM,
    FLEXINOL_300UM,
    load_material,
    parse_material,
)

MODIFIED = '[material]\nbase = "150um"\nh_offset_w_m2k = 30.0\n'   # keeps the preset's name


@pytest.fixture
def modified(tmp_path):
    path = tmp_path / "lab150.toml"
    path.write_text(MODIFIED)
    return load_material(path)


# ----------------------------------------------------------------------------- identity
def test_a_preset_is_filed_under_its_own_name():
    assert FLEXINOL_150UM.key == "150um" and FLEXINOL_300UM.key == "300um"
    assert DEFAULT_MATERIAL is FLEXINOL_150UM and FLEXINOL_150UM.is_preset


def test_a_modified_preset_keeps_its_name_but_gets_a_distinct_key(modified):
    assert modified.name == "150um" and not modified.is_preset
    assert modified.key == f"150um-{modified.fingerprint}" != FLEXINOL_150UM.key
    assert len(modified.fingerprint) == 8 and modified.fingerprint != FLEXINOL_150UM.fingerprint


def test_a_toml_file_equal_to_the_preset_is_the_preset(tmp_path):
    (tmp_path / "same.toml").write_text('base = "150um"\nas_c = 68\n')   # 68 (an int) == the preset's 68.0
    assert load_material(tmp_path / "same.toml") == FLEXINOL_150UM
    assert load_material(tmp_path / "same.toml").key == "150um"


def test_two_differently_calibrated_wires_of_one_name_do_not_collide(tmp_path):
    (tmp_path / "a.toml").write_text('name = "lab"\nbase = "150um"\nas_c = 66.0\n')
    (tmp_path / "b.toml").write_text('name = "lab"\nbase = "150um"\nas_c = 70.0\n')
    a, b = load_material(tmp_path / "a.toml"), load_material(tmp_path / "b.toml")
    assert a.key.startswith("lab-") and b.key.startswith("lab-") and a.key != b.key


def test_internal_signatures_take_a_material_object_not_a_name():
    from sma_mujoco.testbed import RigConfig

    with pytest.raises(TypeError, match="WireMaterial"):
        finger.FingerParams(material="300um")
    with pytest.raises(TypeError, match="WireMaterial"):
        RigConfig(material="300um")
    assert finger.FingerParams(material=FLEXINOL_300UM).material is FLEXINOL_300UM


def test_parse_material_reads_a_preset_or_a_file_relative_to_a_base_dir(tmp_path, modified):
    assert parse_material("300um") is FLEXINOL_300UM
    assert parse_material("lab150.toml", base_dir=tmp_path) == modified
    with pytest.raises(ValueError, match="200um"):
        parse_material("200um")
    with pytest.raises(FileNotFoundError, match="nope.toml"):
        parse_material("nope.toml", base_dir=tmp_path)


# ----------------------------------------------------------------------------- identifications
def test_a_modified_150um_never_reuses_the_preset_identifications(tmp_path, modified):
    preset = finger.FingerParams()
    changed = finger.FingerParams(material=modified)
    for j in finger.JOINTS:
        n = preset.wires[j]
        assert artifacts.identification_path(j, n, FLEXINOL_150UM).exists()       # shipped for the preset
        assert not artifacts.identification_path(j, n, modified).exists()
        assert artifacts.identification_path(j, n, modified, tmp_path).parent == tmp_path
    with pytest.raises(FileNotFoundError, match=modified.key):
        artifacts.load_bundle_identifications(changed, tmp_path)
    # the preset's artifact copied under the modified wire's name is refused, not used
    for j in finger.JOINTS:
        shipped = artifacts.identification_path(j, preset.wires[j], FLEXINOL_150UM)
        shutil.copy(shipped, artifacts.identification_path(j, preset.wires[j], modified, tmp_path))
    with pytest.raises(ValueError, match="identified on the wire 150um, not on 150um-"):
        artifacts.load_bundle_identifications(changed, tmp_path)


@pytest.fixture
def made(monkeypatch):
    """``artifacts.identify_bundle`` standing for the minutes-long identification: the shipped
    artifact of the bundle, re-labelled with the wire; the calls are recorded."""
    calls = []

    def fake_identify_bundle(joint, wires, levels=21, material=DEFAULT_MATERIAL, out=None, progress=None):
        calls.append((joint, wires, material.key))
        data = json.loads(artifacts.shipped_identification_path(joint, wires).read_text())
        data["plant"]["material"] = dataclasses.asdict(material)
        out.parent.mkdir(parents=True, exist_ok=True)
        out.write_text(json.dumps(data))

    monkeypatch.setattr(artifacts, "identify_bundle", fake_identify_bundle)
    return calls


def test_missing_identifications_are_made_once_into_the_cache(tmp_path, modified, made):
    params = finger.FingerParams(material=modified)
    said = []
    models = artifacts.load_bundle_identifications(params, tmp_path, make_missing=True, progress=said.append)
    assert [m.material for m in models] == [modified] * 3
    assert made == [(j, params.wires[j], modified.key) for j in finger.JOINTS]
    assert sum("identifying" in s for s in said) == 3
    artifacts.load_bundle_identifications(params, tmp_path, make_missing=True)
    assert len(made) == 3                                           # cached: nothing identified again
    assert sorted(p.name for p in tmp_path.glob("controller_finger_*")) == sorted(
        f"controller_finger_{j}_{params.wires[j]}x{modified.key}.json" for j in finger.JOINTS)


def test_the_commands_identify_a_new_wire_into_runs_controllers(tmp_path, modified, made, monkeypatch):
    monkeypatch.chdir(tmp_path)
    models = cli.bundle_identifications(finger.FingerParams(material=modified))
    assert [m.material for m in models] == [modified] * 3 and len(made) == 3
    assert len(list((tmp_path / "runs" / "controllers").glob(f"*x{modified.key}.json"))) == 3
    assert len(cli.bundle_identifications(finger.FingerParams())) == 3 and len(made) == 3  # the preset: shipped


def test_the_identification_artifact_is_parsed_into_its_material():
    from sma_mujoco.control.identify import load_identification

    assert load_identification().material == FLEXINOL_150UM


def test_identify_refuses_a_material_or_wire_count_other_than_the_testbeds():
    from sma_mujoco.control import identify
    from sma_mujoco.testbed import Testbed

    tb = Testbed(wires=3)
    with pytest.raises(ValueError, match="300um"):
        identify.identify(levels=2, material=FLEXINOL_300UM, testbed=tb)
    with pytest.raises(ValueError, match="wires=8"):
        identify.identify(levels=2, wires=8, testbed=tb)


# ----------------------------------------------------------------------------- configs
def test_a_sweep_case_on_another_wire_has_another_id(tmp_path, modified):
    from sma_mujoco.studies import sweep

    (tmp_path / "lab150.toml").write_text(MODIFIED)
    doc = {"sweep": {"postures": ["cylindrical"], "paces": ["fast"]}}
    plain = sweep.expand(sweep.parse_config(doc))[0]
    named = sweep.expand(sweep.parse_config({**doc, "base": {"design": {"material": "150um"}}}))[0]
    cfg = sweep.parse_config({**doc, "base": {"design": {"material": "lab150.toml"}}},
                             source=str(tmp_path / "s.toml"))
    from_file = sweep.expand(cfg)[0]
    flag = sweep.expand(dataclasses.replace(sweep.parse_config(doc), material=FLEXINOL_300UM))[0]
    assert plain["material"] is FLEXINOL_150UM and from_file["material"] == modified
    assert sweep.resolve(from_file).params.material == modified
    assert sweep.resolve(flag).params.material is FLEXINOL_300UM
    ids = {plain["id"], named["id"], from_file["id"], flag["id"]}
    assert len(ids) == 4          # the written name, a file's constants and --material all change the id
    assert plain["id"] == sweep.case_id({k: v for k, v in plain.items() if k != "material"})  # presets keep theirs


def test_a_bad_material_in_a_sweep_config_names_the_config_the_place_and_the_key(tmp_path):
    from sma_mujoco.studies import sweep

    (tmp_path / "bad.toml").write_text('base = "150um"\nas_c = "warm"\n')
    doc = {"sweep": {"postures": ["cylindrical"], "paces": ["fast"]},
           "grid": {"design.material": ["150um", "bad.toml"]}}
    with pytest.raises(sweep.ConfigError, match=r"s\.toml: grid 'design.material'\[1\]: .*bad\.toml.*as_c"):
        sweep.parse_config(doc, source=str(tmp_path / "s.toml"))


def test_explore_material_replaces_its_diameters_preset_and_changes_the_study(modified):
    from sma_mujoco.studies.explore import config, design

    cfg = config.parse({})
    lab = cfg.with_material(modified)
    assert lab.space.materials[150] == modified and lab.space.materials[300] is FLEXINOL_300UM
    assert cfg.with_material(FLEXINOL_150UM).fingerprint() == cfg.fingerprint()
    assert lab.fingerprint() != cfg.fingerprint()
    assert design.study_design(material=modified).finger_params().material == modified
    with pytest.raises(config.ConfigError, match="diameter_um"):
        config.parse({"design": {"diameter_um": [300]}}).with_material(modified)


# ----------------------------------------------------------------------------- the flag
@pytest.mark.parametrize("command", [["rollout"], ["limits"], ["tipforce"], ["demo"], ["identify"],
                                     ["sweep", "cfg.toml"], ["explore", "cfg.toml"]])
def test_a_bad_material_file_is_one_line_naming_the_file_and_key(command, tmp_path, monkeypatch, capsys):
    monkeypatch.chdir(tmp_path)
    (tmp_path / "cfg.toml").write_text('[sweep]\npostures = ["cylindrical"]\npaces = ["fast"]\n')
    (tmp_path / "bad.toml").write_text('[material]\nbase = "150um"\ndiameter_m = -1\n')
    before = sorted(p.name for p in tmp_path.iterdir())
    with pytest.raises(SystemExit) as exc:
        cli.main([*command, "--material", "bad.toml"])
    assert exc.value.code == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "bad.toml" in err[0] and "diameter_m" in err[0]
    assert sorted(p.name for p in tmp_path.iterdir()) == before     # nothing written


def test_every_finger_command_takes_a_material():
    parser = cli.build_parser()
    for command in (["rollout"], ["limits"], ["tipforce"], ["demo"], ["identify"], ["sweep", "c.toml"],
                    ["explore", "c.toml"]):
        args = parser.parse_args([*command, "--material", "300um"])
        assert args.material is FLEXINOL_300UM, command
