"""Grey-box identification of a plant from its logs: :func:`identify` fits a model's
parameters to logged runs, :func:`validate` holds a model on a held-out run. A cart-pole's
log (columns ``t, x, theta, u``, :class:`plant.PlantParams`) goes to the cart-pole's fit,
:mod:`analysis.identification.fit` (the method, the settings and the records); a
:class:`plant.Mechanism`'s log (a mapping of its columns) goes to
:mod:`analysis.identification.mechanism_fit`.
"""
from __future__ import annotations

from plant import Mechanism, PlantParams

from analysis.identification.fit import Identification, Validation, _identify, _validate
from analysis.identification.mechanism_fit import _identify_mechanism, _validate_mechanism

__all__ = ["identify", "validate"]


def _check_whole_log(mech, x, theta, u, x_dot, theta_dot) -> None:
    """Refuse a cart-pole's columns beside a mechanism (its log is one mapping, ``t``)."""
    if not (x is None and theta is None and u is None and x_dot is None
            and theta_dot is None):
        raise ValueError(f"t: for the {mech.name} mechanism give the whole log as t (a "
                         "mapping of columns by state name and input name), without x, "
                         "theta, u, x_dot, theta_dot")


def identify(t, x=None, theta=None, u=None, *, known=None, settings=None, x_dot=None,
             theta_dot=None, name="identified") -> Identification:
    """Fit the plant's parameters to one or several logged runs (grey-box, the plant's own
    model).

    Parameters
    ----------
    t, x, theta, u : array_like (N,), or lists of them (one per run)
        The log: time (s, increasing), cart position (m), rod angle (rad, 0 upright unless
        ``settings`` says otherwise) and the force the actuator applied (N), held from each
        sample to the next. Several runs (each column a list, one array per run) share the
        physical parameters; each run has its own segments and initial states. For a
        mechanism (``known`` a :class:`plant.Mechanism`), ``t`` is the whole log, a mapping
        of columns (module notes), and ``x``, ``theta``, ``u`` are not given.
    known : PlantParams, mapping, Mechanism or None
        The values of everything not fitted (``g``, ``J``, the friction model, the force
        limit, ...) and the starting values of what is; a mapping overrides fields of
        ``PAPER``; None: ``PAPER``. A :class:`plant.Mechanism`: its parameters are fitted
        (``settings.fit`` names them; ``settings`` is required), its values the known ones
        and the starting point; ``Identification.params`` is then its fitted
        ``MechanismParams``.
    settings : IdentificationSettings or None
        What to fit and how (None: the defaults, the fit of ``M, m, l, mu, b``).
    x_dot, theta_dot : array_like, list of them, or None
        Measured velocities, if the log has them: first guesses of the segments' initial
        velocities only (for several runs, a list with an array or None per run).
    name : str
        The identified plant's name (a cart-pole's; a mechanism's parameters carry none).

    Returns
    -------
    Identification

    Raises
    ------
    ValueError
        For a bad log (see :func:`check_log`; with several runs the message names the run),
        more than :data:`MAX_ROWS` rows in all, or bad options, before any work; for a fit
        that reaches a degenerate plant (a mass at its lower bound), with the arithmetic
        error as its cause.

    Warns
    -----
    IdentifiabilityWarning
        When the forces seldom exceed the dead zone, or a parameter's relative standard
        error exceeds :data:`MAX_RELATIVE_STDERR`.
    ModelFitWarning
        When a channel's residual RMS exceeds :data:`MAX_NOISE_RATIO` times its noise
        (:func:`noise_rms`).

    See Also
    --------
    Identification : the record it returns
    plant.PlantParams : the parameters it fits
    """
    if isinstance(known, Mechanism):
        _check_whole_log(known, x, theta, u, x_dot, theta_dot)
        return _identify_mechanism(t, known, settings, name)
    if x is None or theta is None or u is None:
        raise TypeError("identify() needs the log's t, x, theta and u (or, for a mechanism, "
                        "the log as t with known=mechanism)")
    return _identify(t, x, theta, u, known=known, settings=settings, x_dot=x_dot,
                     theta_dot=theta_dot, name=name, states=None)


def validate(params, t, x=None, theta=None, u=None, *, settings=None, x_dot=None,
             theta_dot=None) -> Validation:
    """Check a model on a held-out log: the parameters held fixed, only each segment's
    initial state fitted, so the numbers measure the model, not a fit of it.

    The log is cut into segments as :func:`identify` cuts it (``settings.segment``), each
    simulated from its own initial state with the logged force; the initial states are
    fitted to the measured ``x`` and ``theta`` (the same two weighted least-squares
    passes), nothing else. Shorter segments flatter any model: compare models at one
    segment length.

    Parameters
    ----------
    params : PlantParams or Mechanism
        The model to validate (an :attr:`Identification.params`, a plant file, a preset),
        or a :class:`plant.Mechanism` with the values to hold
        (``mechanism.with_params(**identification.params)``).
    t, x, theta, u : array_like (N,), or lists of them (one per run)
        The held-out log, as :func:`identify` takes it (for a mechanism ``t`` is the whole
        log, a mapping of columns, and ``x``, ``theta``, ``u`` are not given).
    settings : IdentificationSettings or None
        The segment length, integrator, iterations and angle convention (``fit``,
        ``friction`` and ``initial`` are not used: the model is ``params``).
    x_dot, theta_dot : array_like, list of them, or None
        Measured velocities, first guesses of the initial velocities only.

    Returns
    -------
    Validation

    Raises
    ------
    TypeError
        When ``params`` is not a :class:`plant.PlantParams` or a :class:`plant.Mechanism`.
    ValueError
        For a bad log (see :func:`check_log`) or bad settings, before any work.
    """
    if isinstance(params, Mechanism):
        _check_whole_log(params, x, theta, u, x_dot, theta_dot)
        return _validate_mechanism(params, t, settings)
    if not isinstance(params, PlantParams):
        raise TypeError(f"params must be a PlantParams or a Mechanism, got "
                        f"{type(params).__name__}")
    if x is None or theta is None or u is None:
        raise TypeError("validate() needs the log's t, x, theta and u (or, for a mechanism, "
                        "the log as t)")
    return _validate(params, t, x, theta, u, settings=settings, x_dot=x_dot,
                     theta_dot=theta_dot)
