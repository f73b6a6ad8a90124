"""The JSON Schema of a config: generated from the config's own fields, and every shipped
config is valid by it (editors complete and check YAML with it)."""

from __future__ import annotations

import json

import jsonschema
import pytest
import yaml
from conftest import ROOT

from mjplan.config import json_schema

CONFIGS = sorted((ROOT / "configs").glob("*.yaml"))


def test_the_committed_schema_is_the_generated_one():
    committed = json.loads((ROOT / "docs" / "config.schema.json").read_text())
    assert committed == json_schema()  # regenerate: mjplan schema > docs/config.schema.json


@pytest.mark.parametrize("config", CONFIGS, ids=lambda p: p.stem)
def test_every_shipped_config_is_valid_and_names_the_schema(config):
    text = config.read_text()
    assert text.splitlines()[0] == "# yaml-language-server: $schema=../docs/config.schema.json"
    jsonschema.validate(yaml.safe_load(text), json_schema())


@pytest.mark.parametrize(
    ("change", "match"),
    [
        ({"planner": {"period": -1.0}}, "less than or equal to the minimum|minimum"),
        ({"planner": {"perio": 0.001}}, "Additional properties"),
        ({"task_space": "joint"}, "is not one of"),
        ({"optimizer": {"max_order": 2.5}}, "is not of type 'integer'"),
    ],
)
def test_the_schema_refuses_what_the_loader_refuses(change, match):
    data = yaml.safe_load((ROOT / "configs" / "rrrtt_constrained.yaml").read_text())
    for key, value in change.items():
        if isinstance(value, dict):
            data.setdefault(key, {}).update(value)
        else:
            data[key] = value
    with pytest.raises(jsonschema.ValidationError, match=match):
        jsonschema.validate(data, json_schema())
