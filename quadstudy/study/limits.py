"""How large a study may be: the defaults of ``quadstudy run`` (``--max-cases``, ``--max-steps``;
``--yes`` lifts them) and the hard limits that hold even then; how large a study file and a horizon
may be (``InputLimits``: ``--max-file-size``, ``--max-horizon``). Kept free of heavy imports so that
the command line can show the defaults in ``--help`` without loading the solvers."""

from __future__ import annotations

import math
import os
from dataclasses import dataclass
from pathlib import Path

#: A study of more cases, or more simulated steps (samples summed over the cases), needs --yes.
DEFAULT_MAX_CASES = 10_000
DEFAULT_MAX_STEPS = 5_000_000


@dataclass(frozen=True)
class Limits:
    """The most cases, and simulated steps (samples summed over cases), a study may expand to."""

    max_cases: int | None = DEFAULT_MAX_CASES
    max_steps: int | None = DEFAULT_MAX_STEPS
    hard: bool = False  # the hard limits: no option lifts them

    def problems(self, path: Path, cases: int, steps: int, upper_bound: bool = False) -> list[str]:
        """One line per limit that ``cases`` / ``steps`` exceed; with ``upper_bound`` they are upper
        bounds, refused only beyond twice a limit (what does not apply, such as a horizon for a PID,
        collapses on expansion, by about half at most)."""
        bound, slack = ("up to ", 1 if self.hard else 2) if upper_bound else ("", 1)
        lines = []
        for count, limit, what, option in (
            (cases, self.max_cases, "cases", "--max-cases"),
            (steps, self.max_steps, "simulated steps", "--max-steps"),
        ):
            if limit is not None and count > slack * limit:
                hint = "split the sweep into several study files" if self.hard else option
                lines.append(
                    f"{path}: the study expands to {bound}{count} {what}, more than the "
                    f"{'hard ' if self.hard else ''}limit of {limit} ({hint})"
                )
        return lines


#: What ``--yes`` still refuses: beyond this, holding the expanded cases alone takes gigabytes (a case
#: definition is a few kB in memory); split such a sweep into several study files.
HARD_LIMITS = Limits(max_cases=200_000, max_steps=200_000_000, hard=True)


#: A study file is refused beyond this size before it is read (``--max-file-size``); with at most one
#: value per ``BYTES_PER_VALUE`` bytes of it. Pure-Python YAML reads about 20,000 values a second, so
#: the default reads or refuses any file in a few seconds; longer data belongs in a ``file`` reference.
DEFAULT_MAX_FILE_BYTES = 1 << 20
BYTES_PER_VALUE = 10
#: Peak memory of one MPC case grows as the square of its horizon (the condensed QP's dense matrices,
#: Q_bar alone 12N x 12N): measured 4.2 kB * N^2 at N = 100, 200 and 400 (tracemalloc peak of one case).
BYTES_PER_HORIZON_SQUARED = 4_300
#: The share of this machine's memory one case may take by default (the rest: other cases, the system).
MEMORY_SHARE = 0.5


def machine_memory() -> int:
    """Physical memory of this machine (bytes; 8 GiB where the system does not say)."""
    try:
        return os.sysconf("SC_PAGE_SIZE") * os.sysconf("SC_PHYS_PAGES")
    except (AttributeError, ValueError, OSError):
        return 8 << 30


def machine_max_horizon(memory: int | None = None) -> int:
    """The largest MPC horizon N whose case fits in ``MEMORY_SHARE`` of ``memory`` (bytes; default
    this machine's): N = sqrt(share * memory / BYTES_PER_HORIZON_SQUARED)."""
    return math.isqrt(int(MEMORY_SHARE * (memory or machine_memory())) // BYTES_PER_HORIZON_SQUARED)


@dataclass(frozen=True)
class InputLimits:
    """How large a study file (bytes; values follow: one per ``BYTES_PER_VALUE`` bytes) and an MPC
    horizon may be. The defaults hold for this machine; a bigger one (a Dask worker) may raise them."""

    max_file_bytes: int = DEFAULT_MAX_FILE_BYTES
    max_horizon: int = machine_max_horizon()

    @property
    def max_values(self) -> int:
        return max(1, self.max_file_bytes // BYTES_PER_VALUE)

    def horizon_problem(self, horizon: int) -> str | None:
        """Why a horizon is beyond the limit (None when it is not)."""
        if horizon <= self.max_horizon:
            return None
        need = BYTES_PER_HORIZON_SQUARED * horizon**2 / 2**30
        return (
            f"horizon {horizon} is more than the limit of {self.max_horizon} (--max-horizon): one case would "
            f"need about {need:.3g} GiB of memory ({BYTES_PER_HORIZON_SQUARED} bytes x N^2), this machine "
            "has "
            f"{machine_memory() / 2**30:.0f} GiB"
        )


#: The defaults: this machine's horizon bound, the default size cap.
INPUT_LIMITS = InputLimits()
