"""Generated paths (issue 7): random reachable cases, the envelope of what the cobot can
physically do, bounds from the laws' theory, and the runner behind ``cobot3d robustness``
(docs/robustness.md).

* :mod:`.generate` — :func:`generate_case` (seed, index) → :class:`Case` (a scenario
  mapping and its id), :class:`Ranges`;
* :mod:`.envelope` — :func:`assess` → :class:`Envelope` (E1 servo, E2 singular sets and
  limits, E3 the person's push), decided before the case runs;
* :mod:`.bounds` — :class:`LawSpec`, the reduced models, :func:`bound_for` →
  :class:`Bound`, :func:`judge` → :class:`Verdict`;
* :mod:`.run` — :func:`run_case`, :func:`run_cases` (a process pool),
  :func:`judge_scenario`, :func:`summarize`, :func:`write_report`.
"""

from cobot3d.robustness.bounds import Bound, LawSpec, Verdict, bound_for, judge
from cobot3d.robustness.envelope import Envelope, assess
from cobot3d.robustness.generate import Case, Ranges, build_case, generate_case
from cobot3d.robustness.run import judge_scenario, run_case, run_cases, summarize, write_report

__all__ = [
    "Bound",
    "Case",
    "Envelope",
    "LawSpec",
    "Ranges",
    "Verdict",
    "assess",
    "bound_for",
    "build_case",
    "generate_case",
    "judge",
    "judge_scenario",
    "run_case",
    "run_cases",
    "summarize",
    "write_report",
]
