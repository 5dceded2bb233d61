"""How large a study may be: the defaults of ``quadstudy run`` (``--max-cases``, ``--max-steps``;
``--yes`` lifts them) and the hard limits that hold even then. Kept free of heavy imports so that the
command line can show the defaults in ``--help`` without loading the solvers."""

from __future__ import annotations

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
        for count, limit, what, option in ((cases, self.max_cases, "cases", "--max-cases"),
                                           (steps, self.max_steps, "simulated steps", "--max-steps")):
            if limit is not None and count > slack * limit:
                hint = "split the sweep into several study files" if self.hard else option
                lines.append(f"{path}: the study expands to {bound}{count} {what}, more than the "
                             f"{'hard ' if self.hard else ''}limit of {limit} ({hint})")
        return lines


#: What ``--yes`` still refuses: beyond this, holding the expanded cases alone takes gigabytes (a case
#: definition is a few kB in memory); split such a sweep into several study files.
HARD_LIMITS = Limits(max_cases=200_000, max_steps=200_000_000, hard=True)
