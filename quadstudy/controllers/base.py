"""The controller interface shared by the MPC and the PID, and what a step hands to the plant.

The simulator calls ``start`` once per case and ``step`` at every sample. ``step`` returns the input
held over the next interval and writes its diagnostics into the case's ``StepLog`` (preallocated,
so the per-step path allocates nothing of its own). A continuous-time controller (the PID of SPEC
section 3) also declares a ``ContinuousLaw`` that the plant integrates together with the airframe.
"""

from __future__ import annotations

from abc import ABC, abstractmethod
from dataclasses import dataclass

import numpy as np

from quadstudy.controllers.statuses import NO_QP
from quadstudy.vehicle.model import LinearModel
from quadstudy.vehicle.plants import ContinuousLaw


@dataclass
class StepLog:
    """Per-step controller diagnostics, (K,) each (see ``Trajectory`` for the meanings)."""

    status: np.ndarray
    iterations: np.ndarray
    cost: np.ndarray
    stage_cost: np.ndarray
    qp_solved: np.ndarray
    active_constraints: np.ndarray

    @classmethod
    def empty(cls, samples: int) -> StepLog:
        return cls(
            status=np.full(samples, NO_QP, dtype=object),
            iterations=np.zeros(samples, dtype=int),
            cost=np.full(samples, np.nan),
            stage_cost=np.full(samples, np.nan),
            qp_solved=np.zeros(samples, dtype=bool),
            active_constraints=np.zeros(samples, dtype=int),
        )


@dataclass
class ControlAction:
    """What one step hands to the plant (reused from step to step).

    u: (4,) held input (N). impulse: (4,) rotor impulses (N s) applied at t_k, or None.
    rate: (nc,) held controller-state rate input of the ``ContinuousLaw``, or None.
    setup_ns: time (ns) the step spent setting something up for the case (a solver set up when first
    needed), which the simulator leaves out of the step's solve time and resets to 0.
    """

    u: np.ndarray
    impulse: np.ndarray | None = None
    rate: np.ndarray | None = None
    setup_ns: int = 0


class Controller(ABC):
    """A sampled controller. ``law`` is None unless it acts in continuous time between samples."""

    law: ContinuousLaw | None = None

    @abstractmethod
    def start(self, model: LinearModel, reference, time: np.ndarray, log: StepLog, x0: np.ndarray) -> None:
        """Prepare a case: model (the controller's own), reference (``references`` model), sample
        times (K,), the log to write into and the initial state (12,)."""

    @abstractmethod
    def step(self, k: int, x: np.ndarray) -> ControlAction:
        """Input for sample k from the measured state x (12,)."""

    @property
    def solver_settings(self) -> dict:
        """The effective settings of the solver the controller uses, for the case log ({}: none)."""
        return {}

    def finish(self) -> None:  # noqa: B027 (an optional hook: most controllers defer nothing)
        """Called once after the last step: fill what the log defers (e.g. stage costs)."""

    def initial_controller_state(self) -> np.ndarray:
        """c(t_0) of the ``ContinuousLaw`` (empty for sampled controllers)."""
        return np.zeros(0)
