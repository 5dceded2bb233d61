"""quadstudy: batch studies of model predictive control for quadcopters.

The Python API (``quadstudy.api``): ``load_study``, ``run_study`` (-> ``Results``), ``simulate``,
``read_log`` and ``StudyError``. They are loaded on first use (module ``__getattr__``), so
``import quadstudy`` stays cheap: it imports no solver, numpy or pandas.
"""

__version__ = "0.1.0"

#: The names of the Python API, loaded from ``quadstudy.api`` when first used.
API = ("Results", "StudyError", "load_study", "read_log", "run_study", "simulate")
__all__ = ["__version__", *API]


def __getattr__(name: str):
    if name in API:
        from quadstudy import api

        return getattr(api, name)
    raise AttributeError(f"module 'quadstudy' has no attribute {name!r}")


def __dir__() -> list[str]:
    return sorted([*globals(), *API])
