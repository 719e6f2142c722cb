"""State estimation on the controller's computer: the steady-state Kalman filter
(:mod:`~controllers.estimators.kalman`), the extended Kalman filter on the plant's own CasADi
step (:mod:`~controllers.estimators.ekf`), and :class:`Observed` (an estimator in front of a
full-state controller; :class:`LQG` its shorthand, :mod:`~controllers.estimators.observed`)."""
