"""A registry of observers by name (`ObserverRegistry`): each observer's class and its options dataclass
(`pdip_mj.controllers.options.ObserverOptions`), from which its options are described, checked and built."""

from __future__ import annotations

import dataclasses
from collections.abc import Mapping
from typing import Any

import numpy as np

from pdip_mj.controllers.options import ObserverOptions
from pdip_mj.errors import InputError

__all__ = ["ObserverRegistry"]


class ObserverRegistry:
    """Observers by name, the first the default.  ``unknown``: the message for a name not here (``{name!r}`` and
    ``{names}`` filled in); ``what``: how a message names one of them (``{name!r}`` filled in); ``sort``: list an
    observer's options in alphabetical order (else in their dataclass's)."""

    def __init__(self, classes: Mapping[str, Any], unknown: str, what: str, sort: bool = True) -> None:
        self.classes = dict(classes)
        self.default = next(iter(self.classes))
        self._unknown, self._what, self._sort = unknown, what, sort

    def __contains__(self, name: object) -> bool:
        return name in self.classes

    def __iter__(self) -> Any:
        return iter(self.classes)

    def key(self, name: str | None) -> str:
        """``name`` (None: the default), else an `InputError` listing the observers."""
        key = self.default if name is None else name
        if key not in self.classes:
            raise InputError(self._unknown.format(name=name, names=", ".join(map(repr, self.classes)),
                                                  default=self.default, plain=", ".join(self.classes)))
        return key

    def options_class(self, name: str | None) -> type[ObserverOptions]:
        options: type[ObserverOptions] = getattr(self.classes[self.key(name)], "Options", ObserverOptions)
        return options

    def describe(self, name: str | None) -> dict[str, Any]:
        """{option: default} of observer ``name`` (a covariance's default c stands for c·I)."""
        return {f.name: f.default for f in dataclasses.fields(self.options_class(name)) if f.init}

    def options(self, name: str | None, given: Mapping[str, Any] | None) -> ObserverOptions:
        """The options of observer ``name``, checked: an unknown one is an `InputError` naming it and listing
        the observer's."""
        key = self.key(name)
        allowed = list(self.describe(key))
        given = dict(given or {})
        unknown = set(given) - set(allowed)
        if unknown:
            listed = sorted(allowed) if self._sort else allowed
            raise InputError(f"{self._what.format(name=key)} takes no option(s) {sorted(unknown)}; its options: "
                             f"{', '.join(listed) or 'none'}")
        return self.options_class(key)(**given)

    def make(self, name: str | None, plant: Any, given: Mapping[str, Any] | None = None, delay: Any = None) -> Any:
        """Observer ``name`` on ``plant`` with the options ``given`` (checked), predicting through the controller's
        input ``delay`` (a `pdip_mj.controllers.delay.DelayModel`, or None: none; not an option of the observer's);
        a design that fails numerically (no stabilising Riccati solution for these covariances) is an `InputError`
        naming the options."""
        key = self.key(name)
        options = self.options(key, given)
        fields = {f.name: getattr(options, f.name) for f in dataclasses.fields(options) if f.init}
        if delay is not None:
            fields["delay"] = delay
        try:
            return self.classes[key](plant, **fields) if fields else self.classes[key](plant)
        except (ArithmeticError, np.linalg.LinAlgError) as error:
            raise InputError(f"{self._what.format(name=key)}: no filter could be designed with its options "
                             f"{dict(given or {})} ({' '.join(str(error).split())}); choose values nearer the "
                             f"defaults") from None
