"""Bundle adjustment for post-excavation inspection (hand-written, the paper's two-step scheme).

* :mod:`.rotation` — Rodrigues exp/log and Jacobians, batched;
* :mod:`.robust` — the Huber loss as IRLS weights;
* :mod:`.schur` — Levenberg-Marquardt with the Schur complement on the points;
* :mod:`.bal` — BAL problems (read, write, solve) to check the solver on public data;
* :mod:`.rig` — stereo-rig BA: pose corrections to the kinematic priors plus points (full and step 1);
* :mod:`.points` — step 2: every point refined with the poses fixed, vectorised;
* :mod:`.triangulate` — closed-form initial points; :mod:`.twostep` — sampling and the two steps;
* :mod:`.synthetic` — sweeps with known answers for tests and benchmarks.
"""

from .bal import BalFormatError, BalProblem, BalResult, read_bal, solve_bal, write_bal
from .points import refine_points
from .rig import BAResult, RigProblem, adjust_poses, full_ba
from .triangulate import triangulate_stereo
from .twostep import TwoStepResult, sample_points, two_step_ba

__all__ = ["BAResult", "BalFormatError", "BalProblem", "BalResult", "RigProblem", "TwoStepResult", "adjust_poses",
           "full_ba", "read_bal", "refine_points", "sample_points", "solve_bal", "triangulate_stereo",
           "two_step_ba", "write_bal"]
