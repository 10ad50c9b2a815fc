"""``mypyc_attr`` for the compiled build's class marks (docs/speed.md), a no-op without
mypy_extensions (pure Python needs nothing of mypyc)."""

from __future__ import annotations

try:
    from mypy_extensions import mypyc_attr
except ImportError:  # pragma: no cover - pure Python without mypy installed

    def mypyc_attr(*attrs: str, **kwattrs: object) -> object:  # type: ignore[misc]
        """A no-op (the marks matter only to mypyc)."""
        return lambda cls: cls


__all__ = ["mypyc_attr"]
