"""Anytime lexicographic planning for large teams with a certified gap (issue #16).

A first plan by LaCAM with PIBT under the lexicographic order (:mod:`.lacam`, over the
per-goal cost-to-go tables of :mod:`.distance`; prioritised planning with LA*,
:mod:`.prioritized`, when it fails), improved by large-neighbourhood search in the manner
of MAPF-LNS (Li et al. 2021; :mod:`.lns`, :mod:`.neighbourhood`) whose replanner is
prioritised planning (not LCBS), and a certified lower bound, the sum of the robots' LA*
optima under the order. The answer is ``optimal``
when the plan's total meets the bound, else ``feasible`` with the best plan and the gap.

>>> from planner.grid import Grid
>>> from planner.costs import CostModel
>>> from planner.problem import MapfProblem
>>> g = Grid.from_strings(["....", ".@@.", "...."])
>>> p = MapfProblem(g, CostModel.unit(g), ((0, 0), (3, 2)), ((3, 0), (0, 2)))
>>> r = anytime(p, time_limit=5.0).result
>>> r.status.value, r.total, r.lower_bound
('optimal', (6,), (6,))
"""

from planner.anytime.config import DEFAULT_SECONDS, AnytimeConfig, AnytimeSolve, Progress
from planner.anytime.lns import anytime

__all__ = ["DEFAULT_SECONDS", "AnytimeConfig", "AnytimeSolve", "Progress", "anytime"]
