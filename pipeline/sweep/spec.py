"""The sweep spec: a scene with ``--vary`` ranges, or a sweep TOML, parsed and validated into variants."""

from __future__ import annotations

import hashlib
import itertools
import json
import math
import re
import tomllib
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Sequence

import numpy as np

from hexfem.errors import InputError

from ..scene import Scene, load_scene, scene_from_dict

_SWEEP_KEYS = ("scene", "set", "vary", "variant")
_RANGE = re.compile(r"^\s*([^:,]+):([^:,]+):([^:,]+)\s*$")
_UNSAFE = re.compile(r"[^A-Za-z0-9.+-]+")


@dataclass(frozen=True)
class Variant:
    """One point of the sweep: its id, the values it sets, and its scene (None if invalid)."""

    id: str
    overrides: dict
    scene: Scene | None
    error: str | None = None


@dataclass(frozen=True)
class SweepSpec:
    """The base scene, the varied parameters (table column order) and every variant."""

    base: Scene
    keys: tuple[str, ...]
    variants: tuple[Variant, ...]
    source: str | None = None


def _scalar(text: str) -> Any:
    text = text.strip()
    if not text:
        raise InputError("empty value in a list of values")
    for kind in (int, float):
        try:
            return kind(text)
        except ValueError:
            pass
    try:
        return tomllib.loads(f"v = {text}")["v"]
    except tomllib.TOMLDecodeError:
        return text  # a bare word: a string


def parse_values(text: str) -> list:
    """``a,b,c`` (TOML values or bare words) or ``start:stop:count`` (evenly spaced).

    >>> parse_values("0.009:0.018:4")
    [0.009, 0.012, 0.015, 0.018]
    """
    m = _RANGE.match(text)
    if m:
        try:
            start, stop, count = float(m[1]), float(m[2]), int(m[3])
        except ValueError:
            raise InputError(f"range {text!r} must be START:STOP:COUNT with numbers and an "
                             "integer count") from None
        if count < 1 or not (math.isfinite(start) and math.isfinite(stop)):
            raise InputError(f"range {text!r}: COUNT must be >= 1 and the ends finite")
        return [float(f"{v:.12g}") for v in np.linspace(start, stop, count)]
    try:
        values = tomllib.loads(f"v = [{text}]")["v"]
    except tomllib.TOMLDecodeError:
        values = [_scalar(s) for s in text.split(",")]
    if not values:
        raise InputError(f"no values in {text!r}")
    return values


def _default(base: Scene, key: str) -> Any:
    data = base.to_dict()
    section, dot, name = key.partition(".")
    sections = [k for k, v in data.items() if isinstance(v, dict)]
    if not dot or section not in sections:
        raise InputError(f"{key!r} is not a scene parameter: use SECTION.KEY with SECTION one of "
                         f"{', '.join(sections)}")
    if name not in data[section]:
        raise InputError(f"unknown scene parameter {key!r}; [{section}] has "
                         f"{', '.join(data[section])}")
    return data[section][name]


def _coerce(key: str, values: list, default: Any) -> list:
    """Integral floats for integer parameters (ranges give floats), integers for float ones
    as floats; duplicates removed."""
    out, seen = [], set()
    for v in values:
        number = isinstance(v, (int, float)) and not isinstance(v, bool)
        if isinstance(default, bool) and not isinstance(v, bool):
            raise InputError(f"{key} is true or false; {v!r} is not")
        if isinstance(default, (int, float)) and not isinstance(default, bool) and not number:
            raise InputError(f"{key} is a number (SI units: metres, newtons); {v!r} is not")
        if isinstance(default, str) and not isinstance(v, str):
            raise InputError(f"{key} is a word; {v!r} is not")
        if isinstance(default, int) and not isinstance(default, bool) and isinstance(v, float):
            if not v.is_integer():
                raise InputError(f"{key} is an integer parameter; {v!r} is not an integer")
            v = int(v)
        elif isinstance(default, float) and isinstance(v, int) and not isinstance(v, bool):
            v = float(v)
        tag = json.dumps(v, sort_keys=True, default=str)
        if tag not in seen:
            seen.add(tag)
            out.append(v)
    return out


def parse_assignment(text: str, *, many: bool = True) -> tuple[str, Any]:
    """``section.key=VALUES`` -> (key, list of values) or, with ``many=False``, one value."""
    key, eq, rest = text.partition("=")
    key = key.strip()
    if not eq or not key or not rest.strip():
        raise InputError(f"{text!r} must be SECTION.KEY=VALUE{'S' if many else ''}")
    return key, parse_values(rest) if many else _scalar(rest)


def _fmt_id_value(v: Any) -> str:
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, float):
        return f"{v:.6g}"
    if isinstance(v, (list, tuple)):
        return "+".join(_fmt_id_value(x) for x in v)
    return _UNSAFE.sub("-", str(v)).strip("-") or "x"


def _variant_id(overrides: dict, short: dict, base_digest: str) -> str:
    blob = json.dumps({"base": base_digest, "set": overrides}, sort_keys=True, default=str)
    digest = hashlib.sha256(blob.encode()).hexdigest()[:8]
    readable = "_".join(f"{short[k]}={_fmt_id_value(v)}" for k, v in overrides.items())[:80]
    return f"{readable or 'base'}_{digest}"


def make_spec(base: Scene, *, vary: dict | None = None, variants: Sequence[dict] | None = None,
              fixed: dict | None = None, source: str | None = None) -> SweepSpec:
    """Variants = each explicit variant (or the base alone) x the Cartesian product of ``vary``.

    Parameters
    ----------
    base : Scene
    vary : dict of str -> list
        ``'section.key' -> values``; the product of all of them is taken.
    variants : list of dict
        Explicit variants ``{'section.key': value, ...}``.
    fixed : dict of str -> value
        Set on the base scene before anything varies (must be valid).
    """
    for key, value in (fixed or {}).items():
        _default(base, key)
        base = base.replace(key, value)
    vary = {k: _coerce(k, list(v), _default(base, k)) for k, v in (vary or {}).items()}
    for k, v in vary.items():
        if not v:
            raise InputError(f"{k}: no values to vary over")
    explicit = [{k: _coerce(k, [x], _default(base, k))[0] for k, x in v.items()}
                for v in (variants or [])] or [{}]
    keys: list[str] = []
    for ex in explicit:
        for k in ex:
            if k in vary:
                raise InputError(f"{k} is set both by a [[variant]] and by [vary] / --vary")
            if k not in keys:
                keys.append(k)
    keys += list(vary)
    names = [k.rpartition(".")[2] for k in keys]
    short = {k: (n if names.count(n) == 1 else k) for k, n in zip(keys, names)}
    out: dict[str, Variant] = {}
    for ex in explicit:
        for values in itertools.product(*vary.values()):
            over = {**ex, **dict(zip(vary, values))}
            over = {k: over[k] for k in keys if k in over}
            scene, error = base, None
            try:
                for k, v in over.items():
                    scene = scene.replace(k, v)
                data = scene.to_dict()  # the validated values (1 -> 1.0 for a float)
                over = {k: data[k.partition(".")[0]][k.partition(".")[2]] for k in over}
                if over:
                    desc = ", ".join(f"{k} = {v}" for k, v in over.items())
                    scene = scene_from_dict({**scene.to_dict(), "description":
                                             f"{base.description} [sweep variant: {desc}]".strip()},
                                            source=base.source)
            except InputError as exc:
                scene, error = None, str(exc)
            vid = _variant_id(over, short, base.digest)
            if vid not in out:  # else the same variant was listed twice
                out[vid] = Variant(vid, over, scene, error)
    return SweepSpec(base, tuple(keys), tuple(out.values()), source=source)


def _flatten(d: dict, prefix: str = "", *, ranges: bool = False) -> dict:
    out = {}
    for k, v in d.items():
        key = f"{prefix}{k}"
        if isinstance(v, dict) and not (ranges and {"start", "stop", "count"} == set(v)):
            out.update(_flatten(v, key + ".", ranges=ranges))
        else:
            out[key] = v
    return out


def _file_vary(where: str, key: str, value: Any) -> list:
    if isinstance(value, dict):
        return parse_values(f"{value['start']}:{value['stop']}:{value['count']}")
    if isinstance(value, str) and _RANGE.match(value):
        return parse_values(value)
    if isinstance(value, list):
        return value
    raise InputError(f"{where}: [vary] {key} must be a list of values, \"START:STOP:COUNT\" or "
                     f"{{start, stop, count}}; got {value!r}")


def load_sweep(path: str | Path, *, vary: Sequence[str] = (), fixed: Sequence[str] = ()) -> SweepSpec:
    """A sweep from a scene file (+ ``--vary`` ranges) or a sweep TOML.

    A sweep TOML has ``scene = "file.toml"`` (relative to it, or a built-in name) or a
    ``[scene]`` table, an optional ``[set]`` table of fixed values, ``[vary]`` (key -> list,
    ``"start:stop:count"`` or ``{start, stop, count}``) and ``[[variant]]`` tables.
    ``vary`` / ``fixed`` are command-line ``KEY=VALUES`` / ``KEY=VALUE`` strings; a ``--vary``
    replaces the file's range for the same key.
    """
    p = Path(path)
    data = None
    if p.is_file():
        try:
            data = tomllib.loads(p.read_text())
        except tomllib.TOMLDecodeError as exc:
            raise InputError(f"{p}: not valid TOML: {exc}") from None
    file_vary, file_fixed, explicit = {}, {}, []
    if data is not None and "name" not in data and any(k in data for k in _SWEEP_KEYS):
        unknown = sorted(set(data) - set(_SWEEP_KEYS))
        if unknown:
            raise InputError(f"{p}: unknown sweep key {unknown[0]!r}; allowed: {', '.join(_SWEEP_KEYS)}")
        scene = data.get("scene")
        if isinstance(scene, dict):
            base = scene_from_dict(scene, source=str(p))
        elif isinstance(scene, str):
            rel = p.parent / scene
            base = load_scene(rel if rel.is_file() else scene)
        else:
            raise InputError(f"{p}: a sweep file needs scene = \"SCENE.toml\" or a [scene] table")
        file_fixed = _flatten(data.get("set", {}))
        file_vary = {k: _file_vary(str(p), k, v)
                     for k, v in _flatten(data.get("vary", {}), ranges=True).items()}
        table = data.get("variant", [])
        if not isinstance(table, list) or not all(isinstance(t, dict) for t in table):
            raise InputError(f"{p}: variants must be [[variant]] tables")
        explicit = [_flatten(t) for t in table]
    else:
        base = load_scene(path)
    for text in fixed:
        k, v = parse_assignment(text, many=False)
        file_fixed[k] = v
    for text in vary:
        k, v = parse_assignment(text)
        file_vary[k] = v
    return make_spec(base, vary=file_vary, variants=explicit, fixed=file_fixed, source=str(p))


def scene_toml(scene: Scene) -> str:
    """The scene as TOML that ``hexfem run`` reads back to the same scene."""

    def val(v: Any) -> str:
        if isinstance(v, bool):
            return "true" if v else "false"
        if isinstance(v, (int, float)):
            return repr(v)
        if isinstance(v, list):
            return "[" + ", ".join(val(x) for x in v) + "]"
        return json.dumps(v)

    lines = []
    for k, v in scene.to_dict().items():
        if not isinstance(v, dict):
            lines.append(f"{k} = {val(v)}")
    for k, v in scene.to_dict().items():
        if isinstance(v, dict):
            lines.append(f"\n[{k}]")
            lines.extend(f"{kk} = {val(vv)}" for kk, vv in v.items())
    return "\n".join(lines) + "\n"

