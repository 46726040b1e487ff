"""Shared fixtures and helpers: the arm plants, the textbook's scenarios by name, and an
extractor stepped frame by frame."""

import math

import pytest
from pydrake.multibody.plant import MultibodyPlant

from diagrams.plants.robots import add_six_dof_arm, add_spherical_arm
from diagrams.scenarios.eye_in_hand import EyeInHandScenario
from diagrams.scenarios.free_camera import example_7_1_pose
from diagrams.scenarios.registry import load_scenario


class ExtractorFrames:
    """An extractor (of dots or of markers) and its context; ``frame(images)`` fixes the
    inputs ``images`` (port name -> value) and runs one periodic update."""

    def __init__(self, system):
        self.system = system
        self.context = system.CreateDefaultContext()

    def frame(self, images: dict):
        for name, image in images.items():
            self.system.GetInputPort(name).FixValue(self.context, image)
        self.context.SetDiscreteState(self.system.EvalUniquePeriodicDiscreteUpdate(self.context))
        return self

    def out(self, name):
        return self.system.GetOutputPort(name).Eval(self.context)

    @property
    def status(self):
        return self.system.Status(int(self.out("status")[0]))

    @property
    def px(self):
        return self.out("features_px").reshape(-1, 2)


def finalized(add_arm, *args):
    """A continuous plant holding one arm, finalized: (plant, arm)."""
    plant = MultibodyPlant(0.0)
    arm = add_arm(plant, *args)
    plant.Finalize()
    return plant, arm


@pytest.fixture(scope="session")
def client():
    """One local Dask cluster of two worker processes for the session's sweeps (a pytest
    worker's): starting one costs seconds, and its workers' compiled kernels are reused."""
    from dask.distributed import Client, LocalCluster
    with LocalCluster(n_workers=2, threads_per_worker=1, processes=True,
                      dashboard_address=None) as cluster, Client(cluster) as dask_client:
        yield dask_client


@pytest.fixture(scope="session")
def spherical():
    """The textbook's spherical RRP arm: (plant, arm)."""
    return finalized(add_spherical_arm)


@pytest.fixture(scope="session")
def six_dof():
    """The 6-DOF arm with the main job's camera mount: (plant, arm); arm.tool is the camera."""
    return finalized(add_six_dof_arm, EyeInHandScenario().camera_mount.GetDeterministicValue())


def example_7_1(angle: float = math.pi / 4, **overrides):
    """Example 7.1 (7.3) rotated by ``angle`` (rad) about the optical axis, with dotted
    overrides."""
    scenario = load_scenario("example-7.1", overrides=overrides or None)
    scenario.camera_pose_initial = example_7_1_pose(math.degrees(angle))
    return scenario
