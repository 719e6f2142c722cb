"""The tests' shorthand for a call from one flat set of keyword arguments: those that are
fields of its settings object (:class:`controllers.MPCSettings`, :class:`controllers.PIDSettings`,
:class:`analysis.SearchSettings`) go into that object, the rest to the call itself
(parametrised tests list both kinds side by side)."""
from __future__ import annotations

from dataclasses import fields

from analysis import SearchSettings, tune_pid
from controllers import MPC, PID, MPCSettings, PIDSettings


def split(settings_class, kw: dict, keyword: str = "settings") -> dict:
    """``kw`` with the fields of ``settings_class`` gathered into ``keyword=``."""
    names = {f.name for f in fields(settings_class)}
    out = {k: v for k, v in kw.items() if k not in names}
    return {**out, keyword: settings_class(**{k: v for k, v in kw.items() if k in names})}


def mpc(plant, *args, **kw) -> MPC:
    """``MPC(plant, *args, **split(MPCSettings, kw))``."""
    return MPC(plant, *args, **split(MPCSettings, kw))


def pid(*args, **kw) -> PID:
    """``PID(*args, **split(PIDSettings, kw))``."""
    return PID(*args, **split(PIDSettings, kw))


def tune(*args, **kw):
    """``tune_pid(*args, **split(SearchSettings, kw, "search"))``."""
    return tune_pid(*args, **split(SearchSettings, kw, "search"))
