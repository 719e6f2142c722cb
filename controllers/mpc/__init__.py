"""Model predictive control on the plant's own CasADi model: the controller
(:mod:`~controllers.mpc.controller`), its NLP and solvers (:mod:`~controllers.mpc.nlp`,
real-time iteration in :mod:`~controllers.mpc.rti`), the generated-code build
(:mod:`~controllers.mpc.codegen`) and the offset-free variant (:mod:`~controllers.mpc.offset_free`)."""
