"""YAML configs loaded into typed, frozen dataclasses.

A config class is a frozen dataclass whose fields are ``int``, ``float``,
``bool``, ``str``, ``Literal[...]``, ``tuple[...]`` of those, ``dict[str, float]``
or another config dataclass (a YAML section). Ranges live in the field's
metadata (see :func:`setting`). Every problem is a :class:`ConfigError` naming
the file (or ``--set``), the dotted key and what was expected.

Example::

    cfg = load_config(ProceduralSceneConfig, "configs/scenes/procedural.yaml",
                      overrides=["layout.lanes_max=4"])

**Composition.** Each setting has one home: a stage file (``configs/rules.yaml``,
``configs/sim.yaml``, ``configs/scenes/procedural.yaml``, ``configs/render.yaml``).
A job's config names the stage files its sections come from under ``compose``
(paths relative to the job file; ``FILE#section`` takes one section of a file)
and holds only its own settings and deliberate overrides::

    compose:
      rules: ../rules.yaml
      bev: ../render.yaml#bev
    simulator:
      categories: {candidates_per_category: 16}   # the job's override of ../sim.yaml

Later wins: the dataclass defaults, the composed stage files, the job file, then
``--set``. :func:`load_config_with_origins` also says where each value came from
(``drivemrp config show --origins``).
"""

from __future__ import annotations

import dataclasses
import math
import os
import types
import typing
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any, TypeVar

import yaml

from drivemrp.errors import ConfigError

C = TypeVar("C")

_MISSING = dataclasses.MISSING


def setting(default: Any, *, min: float | None = None, max: float | None = None, doc: str = "",
            ordered: bool = False) -> Any:
    """A config field with an allowed range and a one-line description.

    ``min``/``max`` bound a number or every element of a tuple of numbers;
    ``ordered=True`` asks a tuple to be non-decreasing (a ``(low, high)`` range).
    """
    metadata = {"min": min, "max": max, "doc": doc, "ordered": ordered}
    if isinstance(default, (list, dict)):
        raise TypeError("use tuples (immutable) for sequence defaults")
    return dataclasses.field(default=default, metadata=metadata)


def mapping_setting(default: Mapping[str, float], *, min: float | None = None, max: float | None = None,
                    doc: str = "") -> Any:
    """A ``dict[str, float]`` config field (a fresh copy of ``default`` per instance)."""
    frozen = dict(default)
    metadata = {"min": min, "max": max, "doc": doc, "ordered": False}
    return dataclasses.field(default_factory=lambda: dict(frozen), metadata=metadata)


def section(cls: type) -> Any:
    """A nested config section with its class's defaults."""
    return dataclasses.field(default_factory=cls)


class _UniqueKeySafeLoader(yaml.SafeLoader):
    """``yaml.SafeLoader`` that refuses a key given twice in one mapping (YAML itself would keep the last)."""


def _construct_unique_mapping(loader: _UniqueKeySafeLoader, node: yaml.MappingNode, deep: bool = False) -> dict:
    seen: dict = {}
    for key_node, _ in node.value:
        key = loader.construct_object(key_node, deep=deep)
        if key in seen:
            raise yaml.constructor.ConstructorError(
                None, None, f"duplicate key '{key}' (line {key_node.start_mark.line + 1}; first on line "
                            f"{seen[key] + 1}); each key once", key_node.start_mark)
        seen[key] = key_node.start_mark.line
    return loader.construct_mapping(node, deep=deep)


_UniqueKeySafeLoader.add_constructor(yaml.resolver.BaseResolver.DEFAULT_MAPPING_TAG, _construct_unique_mapping)

COMPOSE_KEY = "compose"
MAX_CONFIG_BYTES = 1024 * 1024   # a config is kilobytes; a bigger file is a wrong path, not a config
DEFAULT_ORIGIN = "default"


def _read_config_text(path: Path) -> str:
    """The text of a config file: a regular file (not a device, pipe or folder, which could block or never
    end) of at most MAX_CONFIG_BYTES."""
    try:
        if not path.exists():
            raise ConfigError(f"{path}: config file not found")
        if not path.is_file():
            raise ConfigError(f"{path}: not a regular file; expected a YAML config file")
        with path.open("rb") as handle:
            raw = handle.read(MAX_CONFIG_BYTES + 1)
    except OSError as exc:
        raise ConfigError(f"{path}: cannot read config file ({exc.strerror or exc})") from None
    if len(raw) > MAX_CONFIG_BYTES:
        raise ConfigError(f"{path}: over {MAX_CONFIG_BYTES // 2**20} MiB; expected a YAML config file")
    try:
        return raw.decode("utf-8")
    except UnicodeDecodeError as exc:
        raise ConfigError(f"{path}: not UTF-8 text ({exc.reason} at byte {exc.start})") from None


def load_yaml_mapping(path: str | Path) -> dict:
    """Read a YAML file that must hold a mapping (safe loading only; duplicate keys are errors)."""
    path = Path(path)
    text = _read_config_text(path)
    try:
        data = yaml.load(text, Loader=_UniqueKeySafeLoader)  # noqa: S506 (a SafeLoader subclass)
    except yaml.YAMLError as exc:
        raise ConfigError(f"{path}: not valid YAML ({exc})".replace("\n", " ")) from None
    except RecursionError:
        raise ConfigError(f"{path}: nested too deeply to be a config") from None
    if data is None:
        return {}
    if not isinstance(data, dict):
        raise ConfigError(f"{path}: expected a mapping of keys at the top level, got {type(data).__name__}")
    return data


def load_config(cls: type[C], path: str | Path | None = None, overrides: Sequence[str] = ()) -> C:
    """Build ``cls`` from defaults, then the YAML file at ``path`` (with its composed stage files), then
    ``KEY=VALUE`` overrides."""
    return load_config_with_origins(cls, path, overrides)[0]


def load_config_with_origins(cls: type[C], path: str | Path | None = None,
                             overrides: Sequence[str] = ()) -> tuple[C, dict[str, str]]:
    """``(config, {dotted key: where its value came from})`` for every leaf: a stage file, the job file,
    ``--set KEY=VALUE`` or ``default`` (the dataclass)."""
    data: dict = {}
    origins: dict[str, str] = {}
    source = str(path) if path is not None else "<defaults>"
    if path is not None:
        data = _compose(cls, Path(path), origins)
    for override in overrides:
        key, value = parse_override(override)
        _set_dotted(cls, data, key, value, f"--set {override}")
        for leaf in [k for k in origins if k == key or k.startswith(key + ".")]:
            del origins[leaf]
        origins[key] = f"--set {override}"
    config = config_from_dict(cls, data, source=source, origins=origins)
    every = {key: origins.get(key) or _origin_of_parent(key, origins) or DEFAULT_ORIGIN
             for key in _leaf_keys(config_to_dict(config))}
    return config, every


def _origin_of_parent(key: str, origins: Mapping[str, str]) -> str | None:
    """A mapping-valued setting given whole (``label_mix: {...}``) is the origin of its entries."""
    parts = key.split(".")
    for end in range(len(parts) - 1, 0, -1):
        found = origins.get(".".join(parts[:end]))
        if found:
            return found
    return None


def _leaf_keys(tree: Mapping, prefix: str = "") -> list[str]:
    keys = []
    for name, value in tree.items():
        if isinstance(value, Mapping) and value:
            keys += _leaf_keys(value, f"{prefix}{name}.")
        else:
            keys.append(prefix + name)
    return keys


def _compose(cls: type, path: Path, origins: dict[str, str]) -> dict:
    """The job file's data over its composed stage files; ``origins`` gets each given leaf's file."""
    data = load_yaml_mapping(path)
    fields = {f.name: f for f in dataclasses.fields(cls)}
    composed = data.pop(COMPOSE_KEY, None) if COMPOSE_KEY not in fields else None
    merged: dict = {}
    if composed is not None:
        if not isinstance(composed, Mapping):
            raise ConfigError(f"{path}: '{COMPOSE_KEY}' must map section names to stage files, e.g. "
                              f"rules: ../rules.yaml")
        hints = typing.get_type_hints(cls)
        for name, target in composed.items():
            if name not in fields or not dataclasses.is_dataclass(hints[name]):
                sections = sorted(n for n in fields if dataclasses.is_dataclass(hints[n]))
                raise ConfigError(f"{path}: {COMPOSE_KEY}.{name}: not a section of this config (sections: "
                                  f"{', '.join(sections)})")
            if not isinstance(target, str) or not target:
                raise ConfigError(f"{path}: {COMPOSE_KEY}.{name}: expected a stage file path, got {target!r}")
            file_part, _, section = target.partition("#")
            stage_path = (path.parent / file_part)
            stage = load_yaml_mapping(stage_path)
            if section:
                if section not in stage or not isinstance(stage[section], Mapping):
                    raise ConfigError(f"{stage_path}: no section '{section}' (named by {path}: "
                                      f"{COMPOSE_KEY}.{name})")
                stage = dict(stage[section])
            merged[name] = stage
            label = _display_path(stage_path) + (f"#{section}" if section else "")
            for leaf in _leaf_keys(stage, f"{name}."):
                origins[leaf] = label
    own_label = _display_path(path)
    for leaf in _leaf_keys(data):
        origins[leaf] = own_label
    return _deep_merge(merged, data)


def _display_path(path: Path) -> str:
    """A path as people typed it: relative to the working folder when inside it, normalised (no ``..``)."""
    resolved = Path(os.path.normpath(path.absolute()))
    try:
        return str(resolved.relative_to(Path.cwd()))
    except ValueError:
        return str(resolved)


def _deep_merge(base: dict, top: Mapping) -> dict:
    out = dict(base)
    for key, value in top.items():
        if isinstance(value, Mapping) and isinstance(out.get(key), Mapping):
            out[key] = _deep_merge(dict(out[key]), value)
        else:
            out[key] = value
    return out


def parse_override(text: str) -> tuple[str, Any]:
    """``'a.b=0.5'`` -> ``('a.b', 0.5)``; the value is parsed as YAML (numbers, lists, booleans)."""
    key, sep, raw = text.partition("=")
    key = key.strip()
    if not sep or not key:
        raise ConfigError(f"--set {text}: expected KEY=VALUE, for example rules.collision_margin_m=0.5")
    try:
        value = yaml.safe_load(raw) if raw.strip() else ""
    except yaml.YAMLError:
        value = raw
    except RecursionError:
        raise ConfigError(f"--set {key}=...: the value is nested too deeply") from None
    return key, value


def _set_dotted(cls: type, data: dict, key: str, value: Any, origin: str) -> None:
    parts = key.split(".")
    current_cls: Any = cls
    node = data
    for depth, part in enumerate(parts):
        fields = {f.name: f for f in dataclasses.fields(current_cls)}
        if part not in fields:
            prefix = ".".join(parts[:depth])
            where = f"section '{prefix}'" if prefix else "the top level"
            raise ConfigError(f"{origin}: unknown key '{key}' (known at {where}: {', '.join(sorted(fields))})")
        field_type = typing.get_type_hints(current_cls)[part]
        if depth == len(parts) - 1:
            node[part] = value
            return
        if not dataclasses.is_dataclass(field_type):
            raise ConfigError(f"{origin}: '{'.'.join(parts[:depth + 1])}' is a value, not a section")
        child = node.get(part)
        if child is None:
            child = node[part] = {}
        elif not isinstance(child, dict):
            raise ConfigError(f"{origin}: '{'.'.join(parts[:depth + 1])}' must be a section")
        node, current_cls = child, field_type


def config_from_dict(cls: type[C], data: Mapping, *, source: str, prefix: str = "",
                     origins: Mapping[str, str] | None = None) -> C:
    """Validate ``data`` against ``cls`` recursively; unknown keys are errors."""
    origins = origins or {}
    if not isinstance(data, Mapping):
        raise ConfigError(f"{source}: section '{prefix.rstrip('.')}' must be a mapping, got {type(data).__name__}")
    hints = typing.get_type_hints(cls)
    fields = {f.name: f for f in dataclasses.fields(cls)}
    unknown = sorted(set(data) - set(fields))
    if unknown:
        key = prefix + str(unknown[0])
        raise ConfigError(f"{origins.get(key, source)}: unknown key '{key}' "
                          f"(expected one of: {', '.join(sorted(fields))})")
    values = {}
    for name, field in fields.items():
        if name not in data:
            continue
        key = prefix + name
        field_type = hints[name]
        if dataclasses.is_dataclass(field_type):
            values[name] = config_from_dict(field_type, data[name] or {}, source=source, prefix=key + ".",
                                            origins=origins)
        else:
            values[name] = _coerce(data[name], field_type, field.metadata, key, origins.get(key, source))
    try:
        return cls(**values)
    except (ValueError, TypeError) as exc:  # cross-field checks in __post_init__
        # Blame an override of this section when there is one: the file may be fine.
        given = [o for k, o in origins.items() if k.startswith(prefix) and o.startswith("--set")]
        raise ConfigError(f"{given[-1] if given else source}: section '{prefix.rstrip('.') or '<top>'}': "
                          f"{exc}") from None


def describe_type(field_type: Any, metadata: Mapping) -> str:
    """What a field accepts, in words (error messages and the configs reference page)."""
    origin = typing.get_origin(field_type)
    if origin is typing.Literal:
        return "one of " + ", ".join(repr(a) for a in typing.get_args(field_type))
    lo, hi = metadata.get("min"), metadata.get("max")
    bounds = ""
    if lo is not None or hi is not None:
        bounds = f" in [{'-inf' if lo is None else lo}, {'inf' if hi is None else hi}]"
    if origin is tuple:
        args = typing.get_args(field_type)
        plural = {int: "integers", float: "numbers", bool: "booleans (true / false)", str: "strings"}
        inner = plural.get(args[0]) or f"values ({describe_type(args[0], {})})"
        count = "any number of" if (len(args) == 2 and args[1] is Ellipsis) else f"{len(args)}"
        order = " (low <= high)" if metadata.get("ordered") else ""
        return f"a list of {count} {inner}{bounds}{order}"
    if origin is dict:
        return f"a mapping of names to numbers{bounds}"
    names = {int: "an integer", float: "a number", bool: "true or false", str: "a string"}
    return names.get(field_type, str(field_type)) + bounds


def _coerce(value: Any, field_type: Any, metadata: Mapping, key: str, source: str) -> Any:
    def fail(reason: str = "") -> typing.NoReturn:
        shown = repr(value) if not isinstance(value, str) else f"'{value}'"
        extra = f" ({reason})" if reason else ""
        raise ConfigError(f"{source}: key '{key}': expected {describe_type(field_type, metadata)}, got {shown}{extra}")

    origin = typing.get_origin(field_type)
    if origin in (typing.Union, types.UnionType):
        args = [a for a in typing.get_args(field_type) if a is not type(None)]
        if value is None:
            return None
        return _coerce(value, args[0], metadata, key, source)
    if origin is typing.Literal:
        if value not in typing.get_args(field_type):
            fail()
        return value
    if origin is tuple:
        args = typing.get_args(field_type)
        if not isinstance(value, (list, tuple)):
            fail()
        if len(args) == 2 and args[1] is Ellipsis:
            element_types = [args[0]] * len(value)
        else:
            if len(value) != len(args):
                fail(f"{len(value)} values")
            element_types = list(args)
        out = []
        for position, (element, element_type) in enumerate(zip(value, element_types)):
            try:
                out.append(_coerce(element, element_type, {**metadata, "ordered": False}, key, source))
            except ConfigError:
                fail(f"element {position} is {element!r}")
        out = tuple(out)
        if metadata.get("ordered") and any(a > b for a, b in zip(out, out[1:])):
            fail("not in increasing order")
        return out
    if origin is dict:
        if not isinstance(value, Mapping) or not all(isinstance(k, str) for k in value):
            fail()
        return {k: _coerce(v, float, metadata, f"{key}.{k}", source) for k, v in value.items()}
    if field_type is bool:
        if not isinstance(value, bool):
            fail()
        return value
    if field_type is int:
        if isinstance(value, bool) or not isinstance(value, int):
            fail()
    elif field_type is float:
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            fail()
        value = float(value)
        if not math.isfinite(value):
            fail("not finite")
    elif field_type is str:
        if not isinstance(value, str):
            fail()
        return value
    else:
        raise TypeError(f"unsupported config field type {field_type!r} at {key}")
    lo, hi = metadata.get("min"), metadata.get("max")
    if (lo is not None and value < lo) or (hi is not None and value > hi):
        fail("out of range")
    return value


def config_to_dict(config: Any) -> dict:
    """A plain, YAML/JSON-ready dict of a config dataclass (tuples become lists)."""
    def convert(value: Any) -> Any:
        if dataclasses.is_dataclass(value):
            return {f.name: convert(getattr(value, f.name)) for f in dataclasses.fields(value)}
        if isinstance(value, tuple):
            return [convert(v) for v in value]
        if isinstance(value, dict):
            return {k: convert(v) for k, v in value.items()}
        return value

    return convert(config)
