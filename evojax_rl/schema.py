"""One declaration per user setting: its dotted key, default, type, allowed values and help.

A setting is a dataclass field declared with `setting(...)`; the declaration is stored in the field's metadata, so
the config layer (`evojax_rl.settings`: the list of keys, `--set` parsing, `build`, `evojax-rl settings`) and the
range checks (`check`) all read the same entry. Adding a numeric GA setting is one `setting(...)` field on
`GAParams` and the code that uses it.
"""

from __future__ import annotations

import dataclasses
import math
from typing import Any, Iterator, Optional


@dataclasses.dataclass(frozen=True)
class Setting:
    """What a user may set.

    Attributes:
      key: the dotted key of config files, presets and `--set` (e.g. `mutation.rate`).
      default: its value when nothing sets it (lists as tuples).
      help: one line for `evojax-rl settings` and the README.
      kind: `bool`, `int`, `float`, `str`, or `list` (a list of ints, stored as a tuple).
      low, high: inclusive bounds of a number (None: unbounded).
      above: exclusive lower bound of a number (None: none).
      choices: the allowed strings.
      optional: None is allowed (it means "off").
      allowed_text: what is allowed, in words, where the bounds and choices do not say it all (checked elsewhere).
    """

    key: str
    default: Any
    help: str
    kind: type
    low: Optional[float] = None
    high: Optional[float] = None
    above: Optional[float] = None
    choices: Optional[tuple[str, ...]] = None
    optional: bool = False
    allowed_text: Optional[str] = None

    def allowed(self) -> str:
        """What `check_value` accepts, in words."""
        if self.allowed_text is not None:
            return self.allowed_text
        if self.choices is not None:
            return ", ".join(self.choices)
        if self.kind is list:
            return f"a list of integers, each >= {self.low:g}" if self.low is not None else "a list of integers"
        if self.kind is bool:
            return "true or false"
        if self.kind not in (int, float):
            return "a string"
        parts = []
        if self.above is not None:
            parts.append(f"> {self.above:g}")
        if self.low is not None:
            parts.append(f">= {self.low:g}")
        if self.high is not None:
            parts.append(f"<= {self.high:g}")
        words = " and ".join(parts) if parts else ("any integer" if self.kind is int else "any number")
        return f"{words}{' (or none)' if self.optional else ''}"

    def check_value(self, value: Any) -> None:
        """Raises ValueError naming the key, the value and what is allowed, if concrete `value` is not allowed."""
        if value is None and self.optional:
            return
        if self.choices is not None:
            ok = value in self.choices
        elif self.kind is list:
            ok = all(self.low is None or v >= self.low for v in value)
        elif self.kind in (int, float):
            number = float(value)
            ok = (not math.isnan(number) and (self.low is None or number >= self.low)
                  and (self.high is None or number <= self.high) and (self.above is None or number > self.above))
        else:
            ok = True
        if not ok:
            shown = list(value) if isinstance(value, tuple) else value
            raise ValueError(f"{self.key}: {_plain(shown)!r} is not allowed; allowed: {self.allowed()}")


def _plain(value):
    """Numbers as Python numbers (a traced or NumPy scalar prints as its value)."""
    if isinstance(value, (str, bool, list, type(None))):
        return value
    try:
        return value.item()
    except AttributeError:
        return value


def setting(default: Any, key: str, help: str, *, kind: Optional[type] = None, required: bool = False,
            **allowed) -> Any:
    """A dataclass field that is a user setting (see `Setting`); `kind` defaults to the type of `default`.

    `required`: the field itself has no default (it comes before fields without one, as `PolicySpec.hidden`
    does), while the setting still defaults to `default`.
    """
    if kind is None:
        kind = list if isinstance(default, tuple) else type(default)
    metadata = {"setting": Setting(key, default, help, kind, **allowed)}
    if required:
        return dataclasses.field(metadata=metadata)
    return dataclasses.field(default=default, metadata=metadata)


def settings_of(cls) -> Iterator[tuple[str, Setting]]:
    """`(field name, Setting)` of each setting field of dataclass `cls`, in declaration order."""
    for field in dataclasses.fields(cls):
        if "setting" in field.metadata:
            yield field.name, field.metadata["setting"]


def check(instance) -> None:
    """Checks every setting field of dataclass `instance` (concrete values only); ValueError on the first bad one."""
    for name, entry in settings_of(type(instance)):
        entry.check_value(getattr(instance, name))
