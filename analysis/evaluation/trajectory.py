"""The record of one rollout."""
from __future__ import annotations

import json
from dataclasses import dataclass, field, fields
from pathlib import Path
from types import MappingProxyType
from typing import Mapping

import numpy as np

from plant.storage import atomic_write_bytes
from plant.validation import MAGNITUDE_LIMIT, check_bool, check_positive, real_array


def _frozen(a, name="array") -> np.ndarray:
    arr = real_array(name, a)
    arr.setflags(write=False)
    return arr




@dataclass(frozen=True)
class Trajectory:
    """A rollout, time-major (transpose for python-control).

    Attributes
    ----------
    t : ndarray, shape (N+1,)
        Sample times, ``t[0] = 0``.
    s : ndarray, shape (N+1, 4) or (N+1, n_states)
        States ``[x, x_dot, theta, theta_dot]`` (a mechanism's in the order of its
        ``state_names``), including the initial state ``s[0]``.
    u : ndarray, shape (N,)
        Force applied by the actuator during step k (after saturation, before friction).
    info : Mapping[str, ndarray]
        Per-step diagnostics, each shape (N,): the controller's ``last_info`` entries (held
        between controller samples), ``"u_cmd"`` (the unsaturated command) and
        ``"disturbance"`` (the external force, N).
    completed : bool
        Whether the run finished without diverging (False when it stopped early; the arrays
        then end at the last valid state). Whether it also *succeeded* (balanced, on the
        track) is :func:`analysis.evaluation.verdict.success`'s verdict.
    message : str
        Why the run ended.
    dt : float
        Plant step (s).
    meta : Mapping[str, object]
        Free-form description (integrator, plant, controller, and ``"rollout_status"``: the
        code of :data:`plant.simulator.STATUS_MESSAGES` the run ended with).

    See Also
    --------
    simulate : makes one
    compute_metrics : reads one
    """

    t: np.ndarray
    s: np.ndarray
    u: np.ndarray
    info: Mapping[str, np.ndarray] = field(default_factory=dict)
    completed: bool = True
    message: str = ""
    dt: float = 1e-3
    meta: Mapping[str, object] = field(default_factory=dict)

    def __post_init__(self):
        t, s, u = _frozen(self.t, "t"), _frozen(self.s, "s"), _frozen(self.u, "u")
        # a state interleaves each coordinate with its velocity: an even, positive width
        if t.ndim != 1 or s.ndim != 2 or s.shape[0] != t.size or s.shape[1] < 2 \
                or s.shape[1] % 2 or u.shape != (t.size - 1,):
            raise ValueError(f"inconsistent shapes: t {t.shape}, s {s.shape}, u {u.shape}; "
                             "need (N+1,), (N+1, n_states) (n_states even: 4 for the "
                             "cart-pole), (N,)")
        dt = check_positive("dt", self.dt)
        completed = check_bool("completed", self.completed)
        if not isinstance(self.message, str):
            raise TypeError(f"message must be a str, got {type(self.message).__name__}")
        if not isinstance(self.info, Mapping) or not isinstance(self.meta, Mapping):
            raise TypeError("info and meta must be mappings")
        if not np.all(np.isfinite(t)):
            raise ValueError("t must be finite")
        if completed:
            # a completed run is finite and bounded, so its metrics are finite
            for name, arr in (("s", s), ("u", u)):
                if not np.all(np.abs(arr) <= MAGNITUDE_LIMIT):
                    raise ValueError(f"{name} must be finite (within +-{MAGNITUDE_LIMIT:g}) "
                                     "when completed is True")
        info = {}
        for k, v in dict(self.info).items():
            arr = _frozen(v, f"info[{k!r}]")
            if arr.shape != u.shape:
                raise ValueError(f"info[{k!r}] must have shape {u.shape}, got {arr.shape}")
            info[k] = arr
        object.__setattr__(self, "t", t)
        object.__setattr__(self, "s", s)
        object.__setattr__(self, "u", u)
        object.__setattr__(self, "info", MappingProxyType(info))
        object.__setattr__(self, "meta", MappingProxyType(dict(self.meta)))
        object.__setattr__(self, "completed", completed)
        object.__setattr__(self, "dt", dt)

    def __reduce__(self):
        # the read-only mappings do not pickle: rebuild from the fields (as plain dicts), so
        # a trajectory can come back from a worker process (rollout_batch's generic path)
        return (_rebuild_trajectory, ({f.name: (dict(v) if isinstance(v, MappingProxyType)
                                                 else v)
                                       for f in fields(self)
                                       for v in (getattr(self, f.name),)},))

    # convenient views
    @property
    def x(self) -> np.ndarray:
        """Cart position (m), shape (N+1,): the cart-pole's column 0 (a mechanism's
        coordinates are read by name, :mod:`analysis.evaluation.coordinates`)."""
        return self.s[:, 0]

    @property
    def theta(self) -> np.ndarray:
        """Rod angle (rad), shape (N+1,): the cart-pole's column 2."""
        return self.s[:, 2]

    @property
    def n_steps(self) -> int:
        """Number of plant steps N."""
        return self.u.size

    def to_npz(self, path) -> Path:
        """Save (atomically) to a ``.npz`` file; :meth:`from_npz` reads it back."""
        import io

        buf = io.BytesIO()
        arrays = {"t": self.t, "s": self.s, "u": self.u}
        arrays.update({f"info__{k}": v for k, v in self.info.items()})
        header = {"completed": self.completed, "message": self.message, "dt": self.dt,
                  "meta": {k: _jsonable(v) for k, v in self.meta.items()}}
        np.savez(buf, __header__=np.frombuffer(json.dumps(header).encode(), dtype=np.uint8),
                 **arrays)
        return atomic_write_bytes(path, buf.getvalue())

    @classmethod
    def from_npz(cls, path) -> "Trajectory":
        """Read a file written by :meth:`to_npz`."""
        with np.load(path, allow_pickle=False) as z:
            header = json.loads(bytes(z["__header__"]).decode())
            info = {k[len("info__"):]: z[k] for k in z.files if k.startswith("info__")}
            return cls(t=z["t"], s=z["s"], u=z["u"], info=info, completed=header["completed"],
                       message=header["message"], dt=header["dt"], meta=dict(header["meta"]))


def _jsonable(v):
    if isinstance(v, (str, int, float, bool)) or v is None:
        return v
    if isinstance(v, (list, tuple)):
        return [_jsonable(x) for x in v]
    if isinstance(v, dict):
        return {str(k): _jsonable(x) for k, x in v.items()}
    if isinstance(v, np.ndarray):
        return v.tolist()
    if isinstance(v, np.generic):
        return v.item()
    return repr(v)


def _rebuild_trajectory(kwargs) -> Trajectory:
    """A :class:`Trajectory` from its fields (how a pickled one is read back)."""
    return Trajectory(**kwargs)
