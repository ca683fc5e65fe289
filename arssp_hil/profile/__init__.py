"""Bench profiles: the YAML files of `bench_profiles/` found, merged, overridden and validated.

- vocabulary.py: the node types a schema is built of (Num, Str, Vec, Opt, …) and the walk that checks
  a tree against them;
- schema.py: `schema()`, every key a profile has;
- protocol_sections.py: the `protocols:` section as the registered protocols declare it (schema
  fragments, defaults, rules), looked up at call time;
- rules.py: `validate`, the schema and the rules between fields;
- loader.py: `load_profile` and the `Profile` it returns (`extends`, merge, `--set`).
- keys.py: every key path of the schema with its type and allowed values (docs/profiles.md).
"""

from __future__ import annotations

from arssp_hil.profile.loader import Profile, builtin_names, load_profile, yaml_value
from arssp_hil.profile.rules import validate
from arssp_hil.profile.schema import schema

__all__ = ["Profile", "builtin_names", "load_profile", "schema", "validate", "yaml_value"]
