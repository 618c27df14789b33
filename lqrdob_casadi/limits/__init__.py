"""The limit of performance: the least residual any stabilising linear controller leaves within the targets.

:mod:`.plant` parameterises every stabilising controller of the sampled plant (Youla-Kucera),
:mod:`.basis` spans the parameter ``Q`` with stable filters, :mod:`.record` computes the residual
and the control exactly as quadratic forms in ``Q`` (the scenario's record after its settling time,
from rest, and the sensor noise's stationary part), and :mod:`.program` solves the convex program
with cvxpy and checks its answer on the loop as it runs.
"""

from .limit import ConvexLimit, ConvexLimitSummary, convex_limit

__all__ = ["ConvexLimit", "ConvexLimitSummary", "convex_limit"]
