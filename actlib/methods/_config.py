"""Checks shared by every method's frozen ``Config`` (called from their ``__post_init__``)."""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Iterable
from itertools import pairwise

from actlib import checks

#: Bytes per trained parameter: float32 weights, their gradients and AdamW's two moments.
TRAINING_BYTES_PER_PARAMETER = 16


def _least_parameters(widths: tuple[int, ...]) -> int:
    """The fewest parameters a dense stack of hidden ``widths`` can have: inputs and outputs 1 wide."""
    sizes = (1, *(int(w) for w in widths), 1)  # Python ints: NumPy ones would overflow
    return sum((n_in + 1) * n_out for n_in, n_out in pairwise(sizes))


def check_config_numbers(config, *, sizes: Iterable[str] = (), widths: Iterable[str] | None = None) -> None:
    """Refuse a field that is not the kind its annotation names (:func:`actlib.checks.fields`: no
    bool for an int or a float, no 1 for a bool), NaN/Inf in every real-valued field of
    ``config``, sizes that are not positive, and layer widths whose parameters could not be
    trained in memory.

    Args:
        config: a dataclass instance.
        sizes: names of fields holding a layer width (an int) or hidden widths (a sequence of
            ints); each must be a positive integer.
        widths: the fields of ``sizes`` that are layer widths (default: all of them). Their least
            parameter count (each a dense stack between a 1-wide input and output; the real
            inputs only add to it), at :data:`TRAINING_BYTES_PER_PARAMETER` bytes each, must stay
            within :func:`actlib.checks.max_bytes`.

    Raises:
        ValueError: naming the field, what was expected and what was given.
    """
    checks.fields(config)
    name = type(config).__name__
    for field in dataclasses.fields(config):
        value = getattr(config, field.name)
        if checks.is_real(value) and not math.isfinite(value):
            raise ValueError(f"{name}.{field.name} must be a finite number; got {value!r}")
    stacks = {}
    for size in sizes:
        value = getattr(config, size)
        # () = no hidden layer; a lone number (2.5 too) is one width, refused below unless a positive int
        stacks[size] = tuple(value) if isinstance(value, Iterable) else (value,)
        if any(not checks.is_int(w) or w < 1 for w in stacks[size]):
            raise ValueError(f"{name}.{size} must be a positive integer width or a sequence of them; "
                             f"got {value!r}")
    least = {size: _least_parameters(stacks[size]) for size in (sizes if widths is None else widths)}
    if least:
        widest = max(least, key=least.get)
        total = sum(least.values())
        shown = f"{total:.3g}" if total < 10**300 else f"10**{len(str(total)) - 1}"
        checks.allocation(f"{name}.{widest}={getattr(config, widest)!r}", TRAINING_BYTES_PER_PARAMETER * total,
                          what=f"at least {shown} parameters in the config's layers, each with a gradient and "
                               f"two AdamW moments: {TRAINING_BYTES_PER_PARAMETER} bytes")


def check_loss_weights(config, names: Iterable[str]) -> None:
    """Refuse a loss weight of ``config`` (the fields ``names``) that is not a finite number
    ``>= 0``, naming the field, and weights that are all 0 (nothing would be trained).

    Raises:
        ValueError: ``"lambda_fwd must be a finite number >= 0; got -1.0"`` or
            ``"ACFConfig's loss weights ('lambda_align', ...) must not all be 0; got (0.0, ...)"``.
    """
    names = tuple(names)
    weights = tuple(checks.non_negative(name, getattr(config, name)) for name in names)
    if sum(weights) == 0:
        raise ValueError(f"{type(config).__name__}'s loss weights {names} must not all be 0; "
                         f"got {tuple(getattr(config, name) for name in names)}")
