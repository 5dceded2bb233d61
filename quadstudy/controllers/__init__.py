"""Controllers behind one interface (``base.Controller``); their study-file specs (``specs``) by ``kind``.

Importing this package loads the specs only; a controller's implementation is imported by its
spec's ``build()``.
"""

from quadstudy.controllers.specs import ControllerSpec, MPCSpec, PIDSpec

__all__ = ["MPCSpec", "PIDSpec", "ControllerSpec"]
