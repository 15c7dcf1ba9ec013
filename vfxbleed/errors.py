"""Errors the front end reports as bad input (exit code 2)."""
from __future__ import annotations


class InputError(Exception):
    """Bad input: a preset key, a value, a mesh, a file. The message names what is wrong."""


class PresetError(InputError):
    """A preset key that does not exist, a wrong type or an out-of-range value."""

    def __init__(self, source: str, key: str, value: object, problem: str):
        """``key`` "" for problems of the whole file (TOML syntax); ``value`` None when
        there is none (TOML has no null)."""
        self.source, self.key, self.value, self.problem = source, key, value, problem
        what = "" if not key else f"{key}: " if value is None else f"{key} = {_short(value)}: "
        super().__init__(f"{source}: {what}{problem}")


def _short(value: object, limit: int = 120) -> str:
    """repr of ``value``, its middle elided past ``limit`` characters (nested garbage)."""
    text = repr(value)
    return text if len(text) <= limit else f"{text[:limit - 20]} ... {text[-12:]}"


class MeshError(InputError):
    """A mesh that cannot be used (missing, empty, no faces, NaN coordinates)."""


class CacheError(InputError):
    """A cache that is missing, of the wrong format or corrupt."""
