"""The JSON Schema of the spec format, with the options of every registered check.

The spec model leaves each check's options open (they are validated by the check's own
``Options`` model once the check is known); the schema given to editors closes them: the
``checks`` field lists the registered checks and refers to each one's options model, and
``expect`` keys name a registered check.
"""

from __future__ import annotations

import re
from typing import Any

from pydantic import BaseModel
from pydantic.json_schema import models_json_schema

from nlverify.checks.registry import load_all
from nlverify.spec.lti_file import schema_properties
from nlverify.spec.models import Spec

SCHEMA_DIALECT = "https://json-schema.org/draft/2020-12/schema"


def check_options_models() -> dict[str, type[BaseModel]]:
    """The options model of every registered check, by check name."""
    return {name: check.Options for name, check in load_all().items()}


def spec_schema() -> dict[str, Any]:
    """The JSON Schema of a spec, every check's options included.

    Example
    -------
    >>> schema = spec_schema()
    >>> sorted(schema["properties"]["checks"]["anyOf"][1]["properties"])[:2]
    ['incremental', 'montecarlo']
    """
    options = check_options_models()
    models: list[tuple[type[BaseModel], Any]] = [(Spec, "validation")]
    models += [(model, "validation") for model in options.values()]
    refs, document = models_json_schema(models, ref_template="#/$defs/{model}")
    defs: dict[str, Any] = document["$defs"]
    root = defs.pop(refs[(Spec, "validation")]["$ref"].rsplit("/", 1)[-1])
    names = list(options)
    checks = root["properties"]["checks"]
    checks["anyOf"] = [
        {"type": "array", "items": {"enum": names},
         "description": "the checks to run, with their default options"},
        {"type": "object", "additionalProperties": False,
         "description": "the checks to run, each with its options (null: the defaults)",
         "properties": {name: {"anyOf": [refs[(model, "validation")], {"type": "null"}]}
                        for name, model in options.items()}},
    ]
    for name in ("LTI", "Operator", "Controller"):  # {from: FILE} stands for an ss
        defs[name]["properties"].update(schema_properties())
    alternatives = "|".join(re.escape(name) for name in names)
    root["properties"]["expect"]["propertyNames"] = {
        "pattern": f"^({alternatives})(:\\S.*)?$"}
    return {"$schema": SCHEMA_DIALECT, **root, "title": "nlverify spec, format 1",
            "$defs": defs}


def schema_of(what: str) -> dict[str, Any]:
    """The JSON Schema of ``"spec"`` (every check's options included) or ``"campaign"``."""
    if what == "campaign":
        from nlverify.campaign.model import campaign_schema

        return campaign_schema()
    return spec_schema()
