"""Loading a scenario: a TOML file or a preset id, with ``--set`` style overrides.

This is the library side of every command that takes a scenario
(``flexjoint simulate``, ``compare``, ``sweep``, ...); the CLI only parses
its flags and calls :func:`load_scenario`.
"""

from __future__ import annotations

import os
from collections.abc import Sequence
from pathlib import Path
from typing import Any

from .config import Config, apply_overrides, config_from_dict, load_config
from .errors import ConfigError
from .presets import list_presets, preset_dict

__all__ = ["load_scenario", "source_dict", "looks_like_path"]


def looks_like_path(source: str) -> bool:
    """Whether ``source`` names a file (an existing file, a ``.toml`` name or a path with a slash)."""
    p = Path(source)
    return p.is_file() or p.suffix.lower() == ".toml" or os.sep in source or "/" in source


def source_dict(source: str) -> dict[str, Any]:
    """Raw nested dict of ``source``: a TOML file path, or else a preset id.

    Raises
    ------
    ConfigError
        The file is missing or not TOML, or no preset has that id.
    """
    if looks_like_path(source):
        p = Path(source)
        data = load_config(p)
        if isinstance(data, dict):
            data.setdefault("name", p.stem)
        return data
    if source not in list_presets():
        raise ConfigError(
            "preset",
            f"unknown preset {source!r} and no such file; presets: {', '.join(list_presets())}",
        )
    return preset_dict(source)


def load_scenario(source: str | None = None, preset: str | None = None,
                  overrides: Sequence[str] = ()) -> Config:
    """Validated :class:`Config` from a TOML file or a preset, with ``--set`` overrides.

    Parameters
    ----------
    source : str, optional
        Path of a TOML scenario file (a preset id is accepted too).
    preset : str, optional
        Preset id; exactly one of ``source`` and ``preset`` is given.
    overrides : sequence of str
        ``"dotted.key=value"`` strings (values are TOML literals, else
        strings), applied before validation; a list entry is named by its
        index counted from 0 (``controller.joints.1.k1`` or
        ``controller.joints[1].k1``), every entry by ``*``
        (:func:`flexjoint.config.apply_overrides`).

    Raises
    ------
    ConfigError
        Any bad input, naming the field.
    """
    if source is not None and preset is not None:
        raise ConfigError("--preset", "give either --preset NAME or a CONFIG.toml file, not both")
    if source is None and preset is None:
        raise ConfigError("--preset", "give a scenario: --preset NAME or a CONFIG.toml file")
    data = preset_dict(preset) if preset is not None else source_dict(source)  # type: ignore[arg-type]
    for item in overrides:
        key, eq, _ = str(item).partition("=")
        if not eq or not key.strip() or not all(part.strip() for part in key.split(".")):
            raise ConfigError("--set", f"{item!r} must look like section.key=value "
                                       "(e.g. plant.K=2.5)")
    if overrides:
        data = apply_overrides(data, list(overrides))
    return config_from_dict(data)
