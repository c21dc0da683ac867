"""Keys of records that know no configuration (optimizer/schema.py's ``describe``): a nested
record's keys inline, a key under one of several names (a tag), a list entry named by its
title key; and the objective's and the scenarios' TOML form, read and written by them."""
from __future__ import annotations

import json
from dataclasses import dataclass

import pytest

from optimizer import config, schema
from optimizer.errors import ConfigError
from optimizer.objective import Constraint, Measure
from optimizer.schema import key


@dataclass(frozen=True)
class _Part:
    a: str
    b: str = ""

    def __post_init__(self):
        if self.a == "bad":
            raise ValueError(f"a = {self.a!r} is refused by the record itself")


@dataclass(frozen=True)
class _Rec:
    name: str
    part: _Part
    level: float
    sense: str
    note: str = "-"


schema.describe(_Part, a=key(read=schema.string), b=key(read=schema.string, keep=bool))
schema.describe(_Rec,
                name=key(read=schema.variable, title=True),
                part=key(inline=_Part),
                level=key(name="level", tags={"above": "up", "up": "up", "below": "down"},
                          tag="sense", read=lambda v, where, c: schema.number(v, where),
                          hint="give above = L or below = L"),
                note=key(read=schema.string))

_READ = schema.tables(_Rec, "must be a list of records", empty="must list one record at least")


def _read(value):
    return _READ(value, "recs", {})


def test_a_described_record_reads_its_inline_and_tagged_keys_and_writes_them_back():
    recs = _read([{"name": "r1", "a": "x", "up": 2}, {"name": "r2", "a": "y", "b": "z",
                                                      "below": 1, "note": "n"}])
    assert recs == (_Rec("r1", _Part("x"), 2.0, "up"), _Rec("r2", _Part("y", "z"), 1.0, "down",
                                                            "n"))
    # the inline record's keys stand in the table; the tag is written under its first name
    assert schema.plain(recs) == [{"name": "r1", "a": "x", "above": 2.0, "note": "-"},
                                  {"name": "r2", "a": "y", "b": "z", "below": 1.0, "note": "n"}]
    assert _read(schema.plain(recs)) == recs


@pytest.mark.parametrize("value,message", [
    (3, "recs must be a list of records"),
    ([3], "recs must be a list of records"),
    ([], "recs must list one record at least"),
    ([{"name": "r", "a": "x", "up": 1, "zz": 0}],
     "recs[0].zz is not a known key; allowed: a, above, b, below, name, note, up"),
    ([{"name": "r", "a": "x"}], "recs[0] gives no level: give above = L or below = L"),
    ([{"name": "r", "a": "x", "above": 1, "below": 2}],
     "recs[0] gives above and below: give above = L or below = L"),
    ([{"a": "x", "up": 1}], "recs[0].name is missing"),
    ([{"name": "r", "up": 1}], "recs.r.a is missing"),  # named by its title after it
    ([{"name": "r", "a": "x", "below": "low"}], "recs.r.below = 'low' must be a finite number"),
    ([{"name": "r", "a": "bad", "up": 1}], "recs.r.a = 'bad' is refused by the record itself"),
])
def test_a_described_record_says_what_is_wrong_in_one_line_naming_the_key(value, message):
    with pytest.raises(ConfigError) as e:
        _read(value)
    assert str(e.value) == message


def test_describe_refuses_a_field_the_record_has_not_and_a_field_no_key_sets():
    @dataclass(frozen=True)
    class Two:
        x: float
        y: float

    with pytest.raises(TypeError, match="has no field 'z'"):
        schema.describe(Two, x=key(), z=key())
    with pytest.raises(TypeError, match=r"Two.y is neither a key nor set by one"):
        schema.describe(Two, x=key())


def test_a_constraints_bound_is_max_limit_or_min_and_written_as_limit_or_min():
    d = config.paper().to_dict()
    bounds = [{"max": 0.3}, {"limit": 0.3}, {"min": 0.1}]
    d["objective"]["constraints"] = [{"output": "a_p", "reduction": "rms", **b} for b in bounds]
    cfg = config.from_dict(d)
    a_p_rms = Measure("a_p", "rms")
    assert cfg.objective.constraints == (Constraint(a_p_rms, 0.3), Constraint(a_p_rms, 0.3),
                                         Constraint(a_p_rms, 0.1, sense="min"))
    written = cfg.to_dict()["objective"]["constraints"]
    assert written == [{"output": "a_p", "reduction": "rms", "limit": 0.3}] * 2 + [
        {"output": "a_p", "reduction": "rms", "min": 0.1}]
    assert config.from_dict(json.loads(json.dumps(cfg.to_dict()))) == cfg


def test_a_scenario_is_written_with_only_the_keys_it_was_given_beyond_name_weight_parameters():
    d = config.named("robust").to_dict()
    d["scenarios"] = [{"name": "a"}, {"name": "b", "weight": 2, "stop_time": 5, "data": "r.csv",
                                      "parameters": {"V": 10}}]
    d["objective"]["terms"] = [{"output": "a_p", "reduction": "rms", "weight": 1}]
    d["objective"]["constraints"] = []
    d["report"]["figures"] = []
    cfg = config.from_dict(d)
    assert cfg.to_dict()["scenarios"] == [
        {"name": "a", "weight": 1.0, "parameters": {}},
        {"name": "b", "weight": 2.0, "parameters": {"V": 10}, "stop_time": 5.0, "data": "r.csv"}]
    # the default rule (mean) is not written, any other is
    assert "combine" not in cfg.to_dict()["objective"]["terms"][0]
    d["objective"]["terms"][0]["combine"] = "b"
    assert config.from_dict(d).to_dict()["objective"]["terms"][0]["combine"] == "b"


def test_simulate_refuses_an_ssv_value_by_the_rule_a_fixed_parameter_of_the_config_obeys(
        fmu_path, tmp_path, capsys):
    from optimizer import ssp
    from optimizer.__main__ import main
    from optimizer.plant import ModelInfo, PlantError
    with pytest.raises(PlantError) as e:  # a_p is an output: not settable
        ModelInfo.read(fmu_path).check_fixed("a_p", 1.0)
    rule = str(e.value).removeprefix("fmu.parameters: ")
    assert rule.startswith("'a_p' cannot be set (it is output")
    model = ssp.Model.read(fmu_path)
    (tmp_path / "p.ssv").write_bytes(ssp.parameter_set("p", {"a_p": 1.0}, model))
    assert main(["simulate", "--fmu", str(fmu_path), "--ssv", str(tmp_path / "p.ssv")]) == 2
    assert capsys.readouterr().err == (
        f'error: {tmp_path / "p.ssv"}: <Parameter name="a_p">: {rule}\n')
