"""Checks shared by every method's frozen ``Config`` (called from their ``__post_init__``)."""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Iterable

from actlib import checks


def check_config_numbers(config, *, sizes: Iterable[str] = ()) -> None:
    """Refuse NaN/Inf in every real-valued field of ``config``, and sizes that are not positive.

    Args:
        config: a dataclass instance.
        sizes: names of fields holding a layer width (an int) or hidden widths (a sequence of
            ints); each must be a positive integer.

    Raises:
        ValueError: naming the field, what was expected and what was given.
    """
    name = type(config).__name__
    for field in dataclasses.fields(config):
        value = getattr(config, field.name)
        if checks.is_real(value) and not math.isfinite(value):
            raise ValueError(f"{name}.{field.name} must be a finite number; got {value!r}")
    for size in sizes:
        value = getattr(config, size)
        # () = no hidden layer; a lone number (2.5 too) is one width, refused below unless a positive int
        widths = tuple(value) if isinstance(value, Iterable) else (value,)
        if any(not checks.is_int(w) or w < 1 for w in widths):
            raise ValueError(f"{name}.{size} must be a positive integer width or a sequence of them; "
                             f"got {value!r}")
