"""The paper's study in simulation, built on the library and never imported by it: synthetic users
(their own hand size and skeleton), pick-and-drop tasks and trials, the experiment, the demo, pinch
planning and the benchmark helpers."""

from softhand.study.demo import run_demo
from softhand.study.experiment import run_experiment
from softhand.study.scenario import PickAndDropTask, SyntheticUser, make_task, make_user
from softhand.study.trial import TrialResult, run_trial

__all__ = ["PickAndDropTask", "SyntheticUser", "TrialResult", "make_task", "make_user", "run_demo", "run_experiment", "run_trial"]
