"""One registry type for every capability's methods (flow, track, segment, models, apps).

A `Registry` maps a method name, as typed on the command line (``--method NAME``), to a
`Method`: the callable (a function, or a class / factory for stateful methods), a one-line
summary and any capability-specific metadata. Registration order is listing order; the
default is the first registered unless another is marked. Unknown names raise one
`ValueError` message with a did-you-mean suggestion, the same for every capability.

Examples
--------
>>> REG = Registry("flow method")
>>> @REG.register("fast", summary="coarse-to-fine LK")
... def fast(image0, image1): ...
>>> REG.default
'fast'
>>> REG.get("fsat")
Traceback (most recent call last):
...
ValueError: unknown flow method 'fsat' (did you mean 'fast'?); choose one of: fast
"""

from __future__ import annotations

import difflib
from collections.abc import Callable, Iterator, Mapping
from dataclasses import dataclass, field
from typing import Any, Generic, TypeVar

__all__ = ["Method", "Registry", "unknown_choice_message"]

F = TypeVar("F", bound=Callable[..., Any])


@dataclass(frozen=True)
class Method(Generic[F]):
    """A registered method.

    Attributes
    ----------
    name : str
        Registry key.
    function : callable
        What runs the method: a function, or a class / factory for streaming or
        stateful methods.
    summary : str
        One line for listings (``--list-methods``).
    meta : dict
        Capability-specific metadata (for example which inputs a method needs).
    """

    name: str
    function: F
    summary: str
    meta: Mapping[str, Any] = field(default_factory=dict)

    def __call__(self, *args: Any, **kwargs: Any) -> Any:
        """Call `function`."""
        return self.function(*args, **kwargs)


def unknown_choice_message(kind: str, value: object, choices: list[str]) -> str:
    """The one message for an unknown name: ``unknown KIND 'x' (did you mean 'y'?); ...``."""
    hint = ""
    if isinstance(value, str):
        close = difflib.get_close_matches(value, choices, n=1, cutoff=0.6)
        if close:
            hint = f" (did you mean {close[0]!r}?)"
    return f"unknown {kind} {value!r}{hint}; choose one of: {', '.join(choices)}"


class Registry(Mapping[str, Method[F]]):
    """Named methods of one capability, in listing order.

    Parameters
    ----------
    kind : str
        What the entries are, for messages ("flow method", "tracking method").

    Notes
    -----
    A `Registry` is a read-only mapping ``name -> Method`` (``reg["klt"].function``,
    ``"klt" in reg``, iteration in listing order); entries are added with `register`.
    """

    def __init__(self, kind: str) -> None:
        self.kind = kind
        self._methods: dict[str, Method[F]] = {}
        self._default: str | None = None

    def register(
        self,
        name: str,
        function: F | None = None,
        *,
        summary: str,
        default: bool = False,
        **meta: Any,
    ) -> Any:
        """Add a method; usable directly or as a decorator.

        Parameters
        ----------
        name : str
            Registry key (lower case, dashes allowed).
        function : callable, optional
            The method. Omit it to use `register` as a decorator.
        summary : str
            One line for listings.
        default : bool, default False
            Make this the default (otherwise the first registered is).
        **meta
            Stored in `Method.meta`.

        Returns
        -------
        callable
            `function` unchanged (or the decorator when `function` is omitted).

        Raises
        ------
        ValueError
            If `name` is already registered, or a second default is marked.
        """
        if function is None:

            def decorator(func: F) -> F:
                self.register(name, func, summary=summary, default=default, **meta)
                return func

            return decorator
        if name in self._methods:
            raise ValueError(f"{self.kind} {name!r} is already registered")
        if default and self._default is not None:
            raise ValueError(f"{self.kind} default is already {self._default!r}")
        self._methods[name] = Method(name, function, summary, dict(meta))
        if default:
            self._default = name
        return function

    @property
    def default(self) -> str:
        """Name of the default method."""
        if not self._methods:
            raise ValueError(f"no {self.kind} is registered")
        return self._default if self._default is not None else next(iter(self._methods))

    def names(self) -> list[str]:
        """Method names, the default first, then in registration order."""
        default = self.default
        return [default, *(n for n in self._methods if n != default)]

    def summaries(self) -> list[tuple[str, str]]:
        """``(name, summary)`` pairs in `names` order."""
        return [(n, self._methods[n].summary) for n in self.names()]

    def get(self, name: str | None = None, default: Any = None) -> Method[F]:  # type: ignore[override]
        """The method called `name` (the default method when `name` is None).

        Raises
        ------
        ValueError
            If `name` is not registered; the message lists the names and suggests the
            closest one.
        """
        if default is not None:
            raise TypeError("Registry.get takes no fallback; unknown names raise ValueError")
        if name is None:
            name = self.default
        try:
            return self._methods[name]
        except (KeyError, TypeError):
            raise ValueError(unknown_choice_message(self.kind, name, self.names())) from None

    def resolve(self, name: str | None) -> str:
        """Validated method name (the default when `name` is None)."""
        return self.get(name).name

    def __getitem__(self, name: str) -> Method[F]:
        return self.get(name)

    def __iter__(self) -> Iterator[str]:
        return iter(self.names())

    def __len__(self) -> int:
        return len(self._methods)

    def __contains__(self, name: object) -> bool:
        return name in self._methods

    def __repr__(self) -> str:
        return f"Registry({self.kind!r}, {self.names()!r})"
