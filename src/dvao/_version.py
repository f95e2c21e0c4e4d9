"""dvao's version (``dvao.__version__``), in a module of its own so that any layer can read it
without importing the package face :mod:`dvao`, which hands on the notebook API."""

__version__ = "0.1.0"
