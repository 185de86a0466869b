"""Validation of suite and run documents against ``schema.json`` (shipped with the package)."""

from __future__ import annotations

import json
from importlib import resources

from vibrotrack.bench import HarnessError


def load_schema():
    """The JSON Schema (2020-12) of suite and run documents."""
    return json.loads(resources.files("vibrotrack.bench").joinpath("schema.json").read_text(encoding="utf-8"))


def _jsonschema():
    try:
        import jsonschema
    except ImportError:
        raise HarnessError("the benchmark harness validates its JSON with the jsonschema package: "
                           "pip install jsonschema (or the bench extra: pip install \"vibrotrack[bench]\")") from None
    return jsonschema


def validate(doc):
    """Validate a suite document or a run document.

    Raises
    ------
    jsonschema.ValidationError
    """
    jsonschema = _jsonschema()
    jsonschema.validate(doc, load_schema(), cls=jsonschema.Draft202012Validator)


def schema_errors(doc):
    """Readable list of what in ``doc`` breaks the schema (empty when it validates)."""
    jsonschema = _jsonschema()
    v = jsonschema.Draft202012Validator(load_schema())
    errs = []
    for e in v.iter_errors(doc):
        leaves = [e]
        while leaves and leaves[0].context:  # oneOf: report the deepest reasons
            leaves = sorted(leaves[0].context, key=lambda c: -len(c.absolute_path))
        for leaf in leaves[:3]:
            where = "/".join(str(p) for p in leaf.absolute_path) or "(document)"
            errs.append(f"{where}: {leaf.message}")
    return list(dict.fromkeys(errs))
