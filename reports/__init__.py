"""Talking to the user: figures as pure functions (``figures/``), the report's pages
(``pages/``), the PDF document (``document/``), animations (``animation``) and the ``cartpole``
command line (``cli/``, a module per subcommand)."""
