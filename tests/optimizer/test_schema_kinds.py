"""A study kind's settings table read and written by its settings' keys (``schema.describe``
beside the kind): keys read in the order the table gives them, a required key's hint, the
settings' own range errors said as they are, and each kind's table read back as written."""
from __future__ import annotations

import json
from dataclasses import dataclass

import pytest

from optimizer import config, kinds, schema
from optimizer.errors import ConfigError
from optimizer.schema import key


@dataclass(frozen=True)
class _Settings:
    size: int = 2
    step: int = 1
    level: float = 0.0

    def __post_init__(self):
        if self.size < 1:
            raise ValueError(f"toy.size = {self.size!r} must be an integer >= 1")


schema.describe(_Settings, size=key(read=schema.integer), step=key(read=schema.integer),
                level=key(read=schema.finite, hint="the toy's level"))


@dataclass(frozen=True)
class _Needs:
    level: float

    def __post_init__(self):
        if self.level > 1:
            raise ValueError("level is too high")


schema.describe(_Needs, level=key(read=schema.finite, hint="the toy's level"))


def _error(cls, d, **kw) -> str:
    with pytest.raises(ConfigError) as e:
        schema.load(cls, d, "toy", **kw)
    return str(e.value)


def test_given_order_reads_the_keys_as_the_table_gives_them():
    two = {"step": "x", "size": "y"}
    assert _error(_Settings, two) == "toy.size = 'y' must be an integer"
    assert _error(_Settings, two, given_order=True) == "toy.step = 'x' must be an integer"
    assert schema.load(_Settings, {"level": 2, "size": 3}, "toy", given_order=True) \
        == _Settings(3, 1, 2.0)


def test_a_missing_key_says_its_hint_and_a_class_error_naming_its_key_is_said_as_is():
    assert _error(_Needs, {}) == "toy.level is missing (the toy's level)"
    assert _error(_Settings, {"size": 0}) == "toy.size = 0 must be an integer >= 1"
    assert _error(_Needs, {"level": 2}) == "toy.level is too high"


@pytest.mark.parametrize("name", config.shipped())
def test_each_shipped_kinds_table_is_read_back_as_written(name):
    cfg = config.named(name)
    cls = kinds.get(cfg.study.kind)
    written = json.loads(json.dumps(cls.settings_dict(cfg.settings)))
    assert cls.parse_settings(written, cls.name) == cfg.settings
    assert cls.settings_dict(cls.parse_settings(written, cls.name)) == written


def test_calibrate_signals_errors_name_the_key():
    cls = kinds.get("calibrate")
    signal = {"output": "a_p", "sigma": 0.1}
    assert cls.settings_dict(cls.parse_settings({"signals": [signal]}, "calibrate"))["signals"] \
        == [{"output": "a_p", "column": "a_p", "sigma": 0.1, "optional": False}]
    for given, said in (
            ({"output": "a_p"}, "calibrate.signals[0].sigma is missing (the measurement's "
                                "standard deviation, in the output's unit)"),
            ({}, "calibrate.signals[0].sigma is missing (the measurement's standard "
                 "deviation, in the output's unit)"),
            ({"sigma": 0}, "calibrate.signals[0].sigma = 0 must be > 0"),
            ({"sigma": 1, "optional": 1}, "calibrate.signals[0].optional = 1 must be true or "
                                          "false"),
            ({"sigma": 1}, "calibrate.signals[0].output is missing"),
            ({"sigma": 1, "output": "a_p", "column": ""},
             "calibrate.signals[0].column = '' must be a variable name")):
        with pytest.raises(ConfigError) as e:
            cls.parse_settings({"signals": [given]}, "calibrate")
        assert str(e.value) == said
    with pytest.raises(ConfigError) as e:
        cls.parse_settings({"signals": [signal, signal]}, "calibrate")
    assert str(e.value) == "calibrate.signals[1].output = 'a_p' is compared twice"
    with pytest.raises(ConfigError) as e:
        cls.parse_settings({"signals": 3, "starts": "x"}, "calibrate")
    assert str(e.value) == "calibrate.starts = 'x' must be an integer"
