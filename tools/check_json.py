#!/usr/bin/python3
"""Checks each command's --json output against its schema (docs/formats.md, "JSON outputs").

usage: check_json.py SCHEMA_DIR OUTPUT_DIR [--draft]

OUTPUT_DIR holds NAME.jsonl files, one JSON value per line, as tools/json_outputs.sh writes them; each is
checked against SCHEMA_DIR/NAME.schema.json (JSON Schema draft 2020-12, python3-jsonschema). Every output
must have a schema, and every schema an output. With --draft, a schema is inferred for an output that has
none (the types and keys seen, every object closed): a start for a new command's schema. A number must
carry its unit in its name (or an enclosing name: _px, _mm, _deg, _rad, _us, _ms, _s, _dn, _hz, _percent)
or in a description ("dimensionless" where it has none).
"""
import json
import os
import re
import sys

import jsonschema


def infer(values):
    """A schema that the given values satisfy: their types, and for objects the keys of all of them."""
    types = set()
    for v in values:
        if v is None:
            types.add("null")
        elif isinstance(v, bool):
            types.add("boolean")
        elif isinstance(v, int):
            types.add("integer")
        elif isinstance(v, float):
            types.add("number")
        elif isinstance(v, str):
            types.add("string")
        elif isinstance(v, list):
            types.add("array")
        else:
            types.add("object")
    if "number" in types:
        types.discard("integer")
    s = {"type": sorted(types)[0] if len(types) == 1 else sorted(types)}
    objs = [v for v in values if isinstance(v, dict)]
    if objs:
        keys = []
        for o in objs:
            keys += [k for k in o if k not in keys]
        s["properties"] = {k: infer([o[k] for o in objs if k in o]) for k in keys}
        s["required"] = [k for k in keys if all(k in o for o in objs)]
        s["additionalProperties"] = False
    arrs = [v for v in values if isinstance(v, list)]
    items = [x for a in arrs for x in a]
    if items:
        s["items"] = infer(items)
    return s


UNIT = re.compile(r"(_px|_mm|_deg|_rad|_us|_ms|_s|_dn|_hz|_px2|_percent|_1sigma)(\[\])*$")


def undocumented_numbers(s, path="", documented=False):
    """Numbers whose unit is neither in their name (or an enclosing one) nor in a description."""
    if not isinstance(s, dict):
        return []
    documented = documented or bool(s.get("description")) or bool(UNIT.search(path.split(".")[-1]))
    out = [path] if s.get("type") == "number" and not documented else []
    for k, v in s.get("properties", {}).items():
        out += undocumented_numbers(v, path + "." + k, documented)
    if "items" in s:
        out += undocumented_numbers(s["items"], path + "[]", documented)
    for v in s.get("oneOf", []):
        out += undocumented_numbers(v, path, documented)
    return out


def main():
    schemas, outputs = sys.argv[1], sys.argv[2]
    draft = "--draft" in sys.argv[3:]
    names = sorted(f[: -len(".jsonl")] for f in os.listdir(outputs) if f.endswith(".jsonl"))
    bad = 0
    for name in names:
        path = os.path.join(outputs, name + ".jsonl")
        lines = [l for l in open(path, encoding="utf-8").read().split("\n") if l.strip()]
        try:
            values = [json.loads(l) for l in lines]
        except json.JSONDecodeError as e:
            print(f"[  FAILED  ] {name}: not JSON lines: {e}")
            bad += 1
            continue
        if not values:
            print(f"[  FAILED  ] {name}: the command printed no JSON")
            bad += 1
            continue
        sp = os.path.join(schemas, name + ".schema.json")
        if not os.path.exists(sp):
            if draft:
                s = {"$schema": "https://json-schema.org/draft/2020-12/schema", "title": name}
                s.update(infer(values))
                with open(sp, "w", encoding="utf-8") as f:
                    json.dump(s, f, indent=1)
                    f.write("\n")
                print(f"[  DRAFT   ] {name}: {sp} inferred from {len(values)} line(s)")
                continue
            print(f"[  FAILED  ] {name}: no schema {sp}")
            bad += 1
            continue
        schema = json.load(open(sp, encoding="utf-8"))
        nameless = undocumented_numbers(schema)
        if nameless:
            bad += 1
            print(f"[  FAILED  ] {name}: numbers with no unit in their name or description: {', '.join(nameless[:8])}")
        v = jsonschema.Draft202012Validator(schema)
        errs = [(i, e) for i, x in enumerate(values) for e in v.iter_errors(x)]
        if errs:
            bad += 1
            print(f"[  FAILED  ] {name}: {len(errs)} error(s) against {sp}")
            for i, e in errs[:5]:
                where = "/".join(str(p) for p in e.absolute_path) or "(top)"
                print(f"    line {i + 1}, {where}: {e.message[:300]}")
        else:
            print(f"[       OK ] {name}: {len(values)} line(s) match {sp}")
    for f in sorted(os.listdir(schemas)):
        if f.endswith(".schema.json") and f[: -len(".schema.json")] not in names:
            print(f"[  FAILED  ] {f}: a schema with no command output checked against it")
            bad += 1
    return 1 if bad else 0


if __name__ == "__main__":
    sys.exit(main())
