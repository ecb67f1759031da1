"""The ``stratplan`` command line (installed as ``stratplan.cli``)."""
