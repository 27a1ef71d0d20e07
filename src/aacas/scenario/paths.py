"""Field paths: ``evader.speed``, ``pursuers[1].x``, ``obstacles[0].coeffs_x[1]``.

Parsing, formatting and setting them in a scenario's nested data; ``pursuer.x`` is
short for ``pursuers[0].x``.
"""

from __future__ import annotations

import re
from typing import Any

from aacas.core.errors import ConfigError

# ---- field paths ---------------------------------------------------------------------------
_PART = re.compile(r"([A-Za-z_][A-Za-z0-9_]*)((?:\[\d+\])*)")


def parse_path(path: str) -> list[str | int]:
    """``"pursuers[1].x"`` -> ``["pursuers", 1, "x"]``."""
    canonical(path)  # a string
    parts: list[str | int] = []
    for chunk in path.split("."):
        m = _PART.fullmatch(chunk)
        if m is None:
            raise ConfigError(f"{path!r} is not a field path (like evader.speed or pursuers[1].x)")
        parts.append(m.group(1))
        parts.extend(int(i) for i in re.findall(r"\[(\d+)\]", m.group(2)))
    return parts


def format_path(parts: list[Any]) -> str:
    """``["pursuers", 1, "x"]`` -> ``"pursuers[1].x"``."""
    out = ""
    for p in parts:
        if isinstance(p, int):
            out += f"[{p}]"
        elif p != "":
            out += f".{p}" if out else str(p)
    return out


def canonical(path: str) -> str:
    """The path with the ``pursuer.`` short form spelled out (``pursuers[0].``).

    Raises:
        ConfigError: ``path`` is not a string.
    """
    if not isinstance(path, str):
        raise ConfigError(
            f"{path!r:.60} is not a field path (a string like evader.speed or pursuers[1].x)"
        )
    if path.startswith("pursuer."):
        return "pursuers[0]." + path[len("pursuer.") :]
    return path


def _get(data: Any, parts: list[str | int]) -> Any:
    for part in parts:
        data = data[part]
    return data


def _set(data: dict[str, Any], parts: list[str | int], value: Any, path: str) -> None:
    node: Any = data
    for i, part in enumerate(parts[:-1]):
        if isinstance(part, int):
            if not isinstance(node, list) or part >= len(node):
                have = len(node) if isinstance(node, list) else 0
                raise ConfigError(f"{path}: no entry {part} ({format_path(parts[:i])} has {have})")
            node = node[part]
        else:
            if not isinstance(node, dict) or part not in node:
                raise ConfigError(f"unknown scenario field {path!r}{_did_you_mean(node, parts, i)}")
            node = node[part]
    last = parts[-1]
    if isinstance(last, int):
        if not isinstance(node, list) or last >= len(node):
            raise ConfigError(f"{path}: no entry {last}")
    elif not isinstance(node, dict) or (last not in node and not _optional_table(parts)):
        hint = _did_you_mean(node, parts, len(parts) - 1)
        raise ConfigError(f"unknown scenario field {path!r}{hint}")
    node[last] = value


#: Optional tables that a dump leaves out when absent (``evader.filter``, ...): a path may
#: set them whole.
OPTIONAL_TABLES = {("evader", "filter"), ("evader", "sensor"), ("turbulence",), ("well_clear",)}


def _optional_table(parts: list[str | int]) -> bool:
    return tuple(parts) in OPTIONAL_TABLES


def _did_you_mean(node: Any, parts: list[str | int], i: int) -> str:
    """``"; did you mean evader.speed?"``: the key of ``node`` nearest ``parts[i]``."""
    import difflib

    keys = [str(k) for k in node] if isinstance(node, dict) else []
    near = difflib.get_close_matches(str(parts[i]), keys, n=1, cutoff=0.6)
    return f"; did you mean {format_path([*parts[:i], near[0]])}?" if near else ""
