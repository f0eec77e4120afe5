"""``pico config dump [SERVICE]`` and ``pico config schema``: the stack's config file made
discoverable. ``dump`` prints every default from the pydantic models as a file that the stack
accepts (JSON, or YAML with ``--yaml``); ``schema`` prints a JSON Schema of the whole file, for
an editor's completion and checks.

The sections are ``zenoh`` (free-form Zenoh config keys), ``lockstep`` (the latency model, in
ticks) and one per service of ``common.roster.SERVICES``, whose model is the ``Config`` of
that service's class.
"""

from __future__ import annotations

import argparse
import importlib
import json
import sys
from typing import Any

import yaml
from pydantic.json_schema import models_json_schema

from common.config import StrictModel, did_you_mean
from common.lockstep import LockstepConfig
from common.roster import SERVICES
from common.service import Service

ZENOH_SECTION = {
    "type": "object",
    "description": "Zenoh config keys, merged into every session (e.g. transport/auth/usrpwd)",
}


def service_model(name: str) -> type[StrictModel]:
    """The config model of the service ``name``: the ``Config`` of its class in
    ``services.<name>.service`` (the one model every class of that name shares)."""
    module = importlib.import_module(f"services.{name}.service")
    models = {
        cls.Config
        for cls in vars(module).values()
        if isinstance(cls, type) and issubclass(cls, Service) and cls.name == name
    }
    if len(models) != 1:
        raise LookupError(f"services.{name}.service: {len(models)} config models, expected one")
    (model,) = models
    return model


def sections() -> dict[str, type[StrictModel]]:
    """Every modelled section of the config file, in the order a dump shows them."""
    return {"lockstep": LockstepConfig, **{name: service_model(name) for name in SERVICES}}


def defaults(only: str | None = None) -> dict[str, Any]:
    """The config file with every default written out (one section if ``only``)."""
    models = sections()
    chosen = models if only is None else {only: models[only]}
    out: dict[str, Any] = {} if only is not None else {"zenoh": {}}
    out.update({name: model().model_dump(mode="json") for name, model in chosen.items()})
    return out


def schema() -> dict[str, Any]:
    """A JSON Schema (2020-12) of the config file: unknown sections and keys are refused, as the
    services refuse them."""
    models = sections()
    refs, shared = models_json_schema(
        [(model, "validation") for model in models.values()], ref_template="#/$defs/{model}"
    )
    properties: dict[str, Any] = {"zenoh": ZENOH_SECTION}
    for name, model in models.items():
        properties[name] = refs[(model, "validation")]
    return {
        "$schema": "https://json-schema.org/draft/2020-12/schema",
        "title": "PICO stack config file",
        "type": "object",
        "additionalProperties": False,
        "patternProperties": {"^_": {"description": "a comment: keys starting with _ are ignored"}},
        "properties": properties,
        **shared,
    }


def dump(args: argparse.Namespace) -> int:
    known = list(sections())
    if args.service is not None and args.service not in known:
        hint = did_you_mean(args.service, known)
        print(f"pico: config dump: no section '{args.service}'{hint}", file=sys.stderr)
        return 2
    data = defaults(args.service)
    print(yaml.safe_dump(data, sort_keys=False) if args.yaml else json.dumps(data, indent=2))
    return 0


def print_schema(args: argparse.Namespace) -> int:
    print(json.dumps(schema(), indent=2))
    return 0
