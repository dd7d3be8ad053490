"""What every options class shares: validation of each field on construction, one error
for an unknown name (listing the valid ones), ``from_kwargs`` and ``as_dict``; the field
checkers the option classes use."""

from __future__ import annotations

import dataclasses
import math
import numbers
from typing import Any, ClassVar, TypeVar

from ...core.errors import OptionsError

__all__ = ["OptionsBase", "check_number", "check_flag", "check_choice", "numeric_spec"]

_T = TypeVar("_T", bound="OptionsBase")


def check_number(owner: str, name: str, value: Any, *, integer: bool = False,
            minimum: float | None = None, strict: bool = False, optional: bool = False
            ) -> int | float | None:
    """``value`` as an int / float checked against its range, or ``ValueError``."""
    if value is None and optional:
        return None
    kind = "an int" if integer else "a number"
    ok_type = isinstance(value, numbers.Integral if integer else numbers.Real)
    if isinstance(value, bool) or not ok_type:
        extra = " or None" if optional else ""
        raise OptionsError(f"{owner}.{name}: expected {kind}{extra}, got {value!r} "
                         f"({type(value).__name__})")
    out: int | float = int(value) if integer else float(value)
    if not math.isfinite(out):
        raise OptionsError(f"{owner}.{name}: expected a finite number, got {value!r}")
    if minimum is not None and (out <= minimum if strict else out < minimum):
        raise OptionsError(f"{owner}.{name}: must be {'>' if strict else '>='} {minimum}, "
                         f"got {value!r}")
    return out


def check_flag(owner: str, name: str, value: Any) -> bool:
    if not isinstance(value, bool):
        raise OptionsError(f"{owner}.{name}: expected True or False, got {value!r}")
    return value


def check_choice(owner: str, name: str, value: Any, choices: tuple[str, ...]) -> str:
    if not isinstance(value, str) or value not in choices:
        raise OptionsError(f"{owner}.{name}: must be one of {choices}, got {value!r}")
    return value


class OptionsBase:
    """Base of the options dataclasses (FitOptions and the per-solver options): validation
    from ``_spec``, ``from_kwargs`` with one error for unknown names."""

    #: ``{field: spec}`` with spec ``("int" | "float" | "bool", minimum, strict, optional)``
    #: or ``("choice", choices)``.
    _spec: ClassVar[dict[str, tuple]] = {}

    def __post_init__(self) -> None:
        owner = type(self).__name__
        for name, spec in self._spec.items():
            value = getattr(self, name)
            if spec[0] == "bool":
                new: Any = check_flag(owner, name, value)
            elif spec[0] == "choice":
                new = check_choice(owner, name, value, spec[1])
            else:
                kind, minimum, strict, optional = spec
                new = check_number(owner, name, value, integer=kind == "int", minimum=minimum,
                              strict=strict, optional=optional)
            object.__setattr__(self, name, new)  # normalised (e.g. 1 -> 1.0 for a float)

    @classmethod
    def names(cls) -> tuple[str, ...]:
        """The option names, in declaration order."""
        return tuple(f.name for f in dataclasses.fields(cls))  # type: ignore[arg-type]

    @classmethod
    def check_names(cls, names, where: str | None = None) -> None:
        """``ValueError`` listing the valid names if any of ``names`` is not an option."""
        bad = sorted(set(names) - set(cls.names()))
        if bad:
            who = where or cls.__name__
            raise OptionsError(f"{who}: unknown option(s) {bad}; valid options of "
                             f"{cls.__name__}: {list(cls.names())}")

    @classmethod
    def from_kwargs(cls: type[_T], base: _T | None = None, where: str | None = None,
                    **kwargs: Any) -> _T:
        """Options from keyword arguments, optionally on top of ``base``.

        Args:
            base: Options whose fields are kept where ``kwargs`` does not set them.
            where: Prefix of the error message (e.g. ``"solve_lm"``); default the class name.
            **kwargs: Field values.
        Raises:
            ValueError: an unknown name (listing the valid ones) or an invalid value.
        """
        cls.check_names(kwargs, where)
        if base is None:
            return cls(**kwargs)
        if not isinstance(base, cls):
            raise OptionsError(f"{where or cls.__name__}: options must be {cls.__name__}, got "
                             f"{type(base).__name__}")
        return dataclasses.replace(base, **kwargs) if kwargs else base  # type: ignore[type-var]

    def as_dict(self) -> dict[str, Any]:
        """The fields as a plain dict (e.g. for JSON records)."""
        return dataclasses.asdict(self)  # type: ignore[call-overload]


def numeric_spec(kind: str, minimum: float | None = None, strict: bool = False,
         optional: bool = False) -> tuple:
    return (kind, minimum, strict, optional)
