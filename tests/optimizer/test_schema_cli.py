"""The configuration schema (optimizer/schema.py), the exit codes (optimizer/errors.py) and a
refused FMI setter named by the plant, not guessed from fmpy's wording."""
from __future__ import annotations

import json
from dataclasses import dataclass

import pytest

from optimizer import config, errors, schema
from optimizer.errors import ConfigError
from optimizer.schema import key


@pytest.mark.parametrize("name", list(config.shipped()))
def test_every_shipped_study_reads_back_what_it_writes(name):
    cfg = config.named(name)
    data = json.loads(json.dumps(cfg.to_dict()))  # as result.json and checkpoints hold it
    assert config.from_dict(data) == cfg
    assert config.from_dict(data).to_dict() == data


def test_the_default_kinds_table_is_written_for_every_kind_and_the_own_kinds_after_it():
    d = config.named("pareto").to_dict()
    keys = list(d)
    assert keys.index("pso") < keys.index("run") < keys.index("study") < keys.index("pareto")
    assert d["study"] == {"kind": "pareto"}
    assert "study" not in config.paper().to_dict()  # the default kind needs no [study]


@dataclass(frozen=True, kw_only=True)
class _Inner:
    size: int = key(1, read=lambda v, where, c: schema.integer(v, where))
    label: str = key(read=lambda v, where, c: c["size"] * schema.string(v, where),
                     needs=("size",), absent="x")


@dataclass(frozen=True, kw_only=True)
class _Outer:
    inner: _Inner = key(factory=lambda: _Inner(label="x"), read=schema.nested(_Inner))
    gain: float = key(read=schema.positive)
    note: str = key("", keep=bool)

    def validate(self, where: str) -> None:
        if self.gain > 10 and not self.note:
            raise ConfigError(f"{where or 'config'}: a gain above 10 needs a note")


def test_schema_reads_in_dependency_order_and_writes_in_field_order():
    o = schema.load(_Outer, {"gain": 2, "inner": {"label": "ab", "size": 3}})
    assert o == _Outer(inner=_Inner(size=3, label="ababab"), gain=2.0)
    assert schema.dump(o) == {"inner": {"size": 3, "label": "ababab"}, "gain": 2.0}
    assert schema.load(_Outer, {"gain": 1}).inner == _Inner(size=1, label="x")  # absent: read as "x"


@pytest.mark.parametrize("table,message", [
    ({"gain": 1, "zz": 0}, "config.zz is not a known key; allowed: gain, inner, note"),
    ({}, "gain is missing"),
    ({"gain": 0}, "gain = 0 must be in (0, inf]"),
    ({"gain": 1, "inner": {"size": 1.5}}, "inner.size = 1.5 must be an integer"),
    ({"gain": 1, "inner": {"label": 3}}, "inner.label = 3 must be a string"),
    ({"gain": 1, "inner": []}, "inner must be a table"),
    ({"gain": 20}, "config: a gain above 10 needs a note"),
])
def test_schema_errors_are_one_line_naming_the_key(table, message):
    with pytest.raises(ConfigError) as e:
        schema.load(_Outer, table)
    assert str(e.value) == message


def test_a_design_variable_fixed_anywhere_is_refused_by_the_one_rule():
    d = config.named("robust").to_dict()
    d["fmu"]["parameters"]["k_sf"] = 1.0
    with pytest.raises(ConfigError, match=r"^fmu.parameters.k_sf: a design variable cannot be "
                                          r"fixed by \[fmu.parameters\]$"):
        config.from_dict(d)
    d = config.named("robust").to_dict()
    d["scenarios"][1]["parameters"]["c_p"] = 1.0
    with pytest.raises(ConfigError, match=r"^scenarios.B10_heavy.parameters.c_p: a design "
                                          r"variable cannot be fixed by a scenario$"):
        config.from_dict(d)


def test_each_kind_of_error_has_its_own_exit_code():
    classes = [errors.ConfigError, errors.RunFolderError, errors.CampaignFailed,
               errors.ExecutorLost, errors.CampaignInterrupted]
    codes = [c.exit_code for c in classes]
    assert codes == [2, 3, 4, 1, 130]
    assert set(codes) <= set(errors.EXIT_CODES)
    assert not issubclass(errors.RunFolderError, errors.ConfigError)
    assert not issubclass(errors.CampaignFailed, errors.ConfigError)


def test_a_run_folder_that_cannot_be_used_exits_3_not_as_a_config_error(tmp_path, capsys):
    from optimizer.__main__ import main
    assert main(["resume", str(tmp_path / "none")]) == 3
    assert capsys.readouterr().err == f"error: run folder {str(tmp_path / 'none')!r} does not exist\n"
    assert main(["resume", str(tmp_path), "--seed", "1"]) == 2


def test_every_command_refuses_the_flags_its_add_arguments_does_not_declare():
    from optimizer.__main__ import COMMANDS
    assert COMMANDS["simulate"]().flags() == ["fmu", "time_limit", "ssv"]
    assert COMMANDS["config"]().flags() == COMMANDS["studies"]().flags() == []
    assert "trust_fmu" in COMMANDS["resume"]().flags()
    assert "seed" not in COMMANDS["resume"]().flags()
    assert set(COMMANDS["run"]().flags()) == set(COMMANDS["paper"]().flags())


class _Setter:
    """A slave whose fmi2SetReal returns an error, as fmpy reports it."""

    def setReal(self, vrs, values):
        from fmpy.fmi1 import FMICallException
        raise FMICallException("fmi2SetReal", 3)


def test_a_refused_setter_is_named_and_carried_to_the_trial_and_the_cli():
    from optimizer import fmi
    from optimizer.__main__ import _refused
    from optimizer.plant import Evaluation, Refusal
    slave = fmi._Slave()
    slave._fmu, slave._SET = _Setter(), {"Real": "setReal"}
    with pytest.raises(fmi.Refused) as e:
        slave._set([("Real", 1, 0.0, True)])
    assert e.value.function == "fmi2SetReal"
    assert str(e.value) == "fmi2SetReal failed with status 3 (error)."

    cfg = config.named("robust")
    problem = cfg.problem()
    design = {n: 1.0 for n in cfg.design_names}
    refusal = Refusal("fmi2SetReal", "m_p = 0  must be > 0")
    evs = [Evaluation(design, {}) for _ in cfg.scenarios]
    evs[2] = Evaluation(design, {}, "fmu_error", f"{e.value} m_p = 0 must be > 0", refusal=refusal)
    [trial] = problem.score([list(design.values())], evs)
    assert trial.status == "fmu_error" and trial.refusal.function == "fmi2SetReal"
    assert trial.refusal.scenario == cfg.scenarios[2].name
    with pytest.raises(ConfigError) as refused:
        _refused(trial)
    assert str(refused.value) == (f"simulate: the FMU refuses a value (scenario "
                                  f"{cfg.scenarios[2].name}): m_p = 0 must be > 0")
    ok = problem.score([list(design.values())], [Evaluation(design, {}) for _ in cfg.scenarios])
    assert ok[0].refusal is None
    _refused(ok[0])  # nothing refused: no error


def test_the_plant_names_the_fmi_call_that_refused_a_value(fmu_path):
    """The FMU itself refuses k_sf = -1 in fmi2SetReal (Fatal: the only status a pythonfmu
    slave's exception can give); the plant names that call and the FMU's reason, and the
    next design runs on a new instance."""
    from optimizer.campaign import plant_spec
    from optimizer.plant import FmuPlant
    cfg = config.paper()
    with FmuPlant(plant_spec(cfg, fmu_path)) as plant:
        refused = plant.evaluate({**cfg.baseline, "k_sf": -1.0})
        simulated = plant.evaluate(cfg.baseline)
    assert refused.status == "fmu_error" and refused.refusal.function == "fmi2SetReal"
    assert refused.refusal.message == "k_sf = -1 is outside the allowed range (0, inf) N/m"
    assert refused.reason.startswith("fmi2SetReal failed with status 4 (fatal).")
    assert simulated.ok and simulated.refusal is None
