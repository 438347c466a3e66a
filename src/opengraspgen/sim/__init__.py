"""MuJoCo shake-test simulator: the labeller every stage trusts (docs/design.md §9, docs/calibration.md)."""

from opengraspgen.sim.model import SimObject
from opengraspgen.sim.params import SimParams
from opengraspgen.sim.shake import ShakeSimulator, TrialBatch, sim_params_hash

__all__ = ["ShakeSimulator", "SimObject", "SimParams", "TrialBatch", "sim_params_hash"]
