"""A posture found for you: Drake's InverseKinematics for the joint positions that put one frame
(the camera) at a pose relative to another (the target), within each joint's limits less a
margin, the robot clear of itself and of the camera's lines of sight to the target's points,
as near the middle of the joints' ranges as it can."""

from __future__ import annotations

import numpy as np
from pydrake.geometry import (CollisionFilterDeclaration, Cylinder, GeometrySet,
                             ProximityProperties, Role)
from pydrake.math import RigidTransform, RotationMatrix
from pydrake.multibody.inverse_kinematics import InverseKinematics
from pydrake.solvers import Solve

MARGIN = 0.1  # of each bounded joint's range, kept from either limit
CLEARANCE = 0.005  # m between the robot's own collision geometries
INFLUENCE = 0.05  # m: pairs farther apart than this do not enter the clearance constraint
POSITION_TOLERANCE = 1e-4  # m
ANGLE_TOLERANCE = 1e-3  # rad
STARTS = 20  # initial guesses: the nominal posture, then random ones (seeded)
UNBOUNDED_SPAN = np.pi  # a joint without limits starts within this of its nominal position
SIGHT_RADIUS = 0.005  # m: a line of sight's thickness
SIGHT_GAP = 0.03  # m: a line of sight starts this far from the camera and ends this short


class PostureNotFound(Exception):
    """No posture meets the constraints; the message says which one stands in the way."""


def add_sight_lines(plant, camera, p_CP: np.ndarray) -> set:
    """Collision cylinders along the camera's lines of sight to the points p_CP (in the
    frame ``camera``, on an unfinalized plant), SIGHT_GAP short at either end; their ids."""
    body, X_BC = camera.body(), camera.GetFixedPoseInBodyFrame()
    ids = set()
    for i, p in enumerate(np.asarray(p_CP, dtype=float)):
        distance = np.linalg.norm(p)
        length = distance - 2 * SIGHT_GAP
        if length <= 0:
            continue
        axis = p / distance
        X_CG = RigidTransform(RotationMatrix.MakeFromOneVector(axis, 2), axis * distance / 2)
        ids.add(plant.RegisterCollisionGeometry(body, X_BC @ X_CG,
                                                Cylinder(SIGHT_RADIUS, length),
                                                f"sight_line_{i}", ProximityProperties()))
    return ids


def solve_posture(plant, scene_graph, root_context, camera, target, X_TC: RigidTransform,
                  movable: np.ndarray, nominal: np.ndarray, sight_lines=frozenset(),
                  visuals=frozenset(), margin: float = MARGIN,
                  seed: int = 0) -> np.ndarray:
    """Every position of ``plant`` (finalized, in a diagram with ``scene_graph`` whose context is
    ``root_context``) that put the frame ``camera`` at X_TC in the frame ``target``, the
    positions where ``movable`` holds one ``margin`` of their range inside their limits (the
    others, a gripper's, within theirs, drawn towards ``nominal``: the plant's couplers, which
    Drake's IK keeps, may not allow them there), no two collision geometries of the
    plant nearer than CLEARANCE (`set_collision_pairs`: the ``sight_lines`` of
    `add_sight_lines` clear of everything, ``visuals`` of `visuals_as_obstacles` included);
    the cost pulls towards ``nominal`` scaled by each range. Raises PostureNotFound naming
    the constraint that no posture meets."""
    plant_context = plant.GetMyMutableContextFromRoot(root_context)
    plant.SetPositions(plant_context, nominal)
    collisions = set_collision_pairs(scene_graph, root_context, sight_lines, visuals)
    rng = np.random.default_rng(seed)
    lower, upper = plant.GetPositionLowerLimits(), plant.GetPositionUpperLimits()
    bounded = np.isfinite(lower) & np.isfinite(upper)
    span = np.where(bounded, upper - lower, 2 * UNBOUNDED_SPAN)

    def attempt(tries: int, orientation=True, keep_margin=True, clear=collisions):
        inside = np.where(movable & bounded, margin * span if keep_margin else 0.0, 0.0)
        lo, hi = lower + inside, upper - inside
        for k in range(tries):
            ik = InverseKinematics(plant, plant_context, with_joint_limits=False)
            q, program = ik.q(), ik.prog()
            program.AddBoundingBoxConstraint(lo, hi, q)
            ik.AddPositionConstraint(camera, np.zeros(3), target,
                                     X_TC.translation() - POSITION_TOLERANCE,
                                     X_TC.translation() + POSITION_TOLERANCE)
            if orientation:
                ik.AddOrientationConstraint(target, X_TC.rotation(), camera, RotationMatrix(),
                                            ANGLE_TOLERANCE)
            if clear:
                ik.AddMinimumDistanceLowerBoundConstraint(CLEARANCE, INFLUENCE)
            program.AddQuadraticErrorCost(np.diag(1.0 / span ** 2), nominal, q)
            start = nominal if k == 0 else np.where(
                ~movable, nominal, np.where(bounded, rng.uniform(np.where(bounded, lo, 0.0),
                                                                 np.where(bounded, hi, 0.0)),
                                            nominal + rng.uniform(-UNBOUNDED_SPAN,
                                                                  UNBOUNDED_SPAN,
                                                                  len(nominal))))
            program.SetInitialGuess(q, np.clip(start, lo, hi))
            result = Solve(program)
            if result.is_success():
                return result.GetSolution(q)
        return None

    q = attempt(STARTS)
    if q is not None:
        return np.clip(q, lower, upper)
    relaxed = STARTS // 4
    if attempt(relaxed, orientation=False, keep_margin=False, clear=False) is None:
        raise PostureNotFound("the camera cannot reach that position (out of the arm's reach)")
    if attempt(relaxed, keep_margin=False, clear=False) is None:
        raise PostureNotFound("the arm reaches that position but cannot turn the camera to "
                              "that orientation there")
    q = attempt(relaxed, clear=False)
    if q is None:
        raise PostureNotFound(f"every posture there lies within {margin:.0%} of a joint's "
                              "range from its limit")
    raise PostureNotFound(in_the_way(plant, scene_graph, root_context, q, sight_lines))


def in_the_way(plant, scene_graph, root_context, q: np.ndarray, sight_lines) -> str:
    """What keeps the posture ``q`` (every constraint met but the clearance) from being clear,
    as a person reads it: the bodies across the camera's lines of sight, else the two bodies
    nearest each other."""
    plant.SetPositions(plant.GetMyMutableContextFromRoot(root_context), q)
    context = scene_graph.GetMyContextFromRoot(root_context)
    query = scene_graph.get_query_output_port().Eval(context)
    inspector = query.inspector()
    near = sorted(query.ComputeSignedDistancePairwiseClosestPoints(CLEARANCE),
                  key=lambda pair: pair.distance)

    def body(geometry) -> str:
        return plant.GetBodyFromFrameId(inspector.GetFrameId(geometry)).name()

    across = sorted({body(pair.id_B if pair.id_A in sight_lines else pair.id_A)
                     for pair in near if (pair.id_A in sight_lines) != (pair.id_B in
                                                                         sight_lines)})
    if across:
        return (f"the robot's own {', '.join(across)} stands between the camera and the "
                "target in every posture found (the camera mount looks at the robot)")
    pairs = [(body(pair.id_A), body(pair.id_B)) for pair in near]
    shown = f" ({pairs[0][0]} and {pairs[0][1]})" if pairs else ""
    return (f"every posture there brings the robot within {CLEARANCE * 1e3:g} mm of "
            f"itself{shown}")


def visuals_as_obstacles(plant, scene_graph, model_instance) -> set:
    """Copies of the visual geometries of ``model_instance`` as collision geometry (Drake takes
    a mesh's convex hull) on an unfinalized plant, so that a line of sight can be checked
    against what the camera would see; their ids."""
    inspector = scene_graph.model_inspector()
    ids = set()
    for body in plant.GetBodyIndices(model_instance):
        body = plant.get_body(body)
        for geometry in plant.GetVisualGeometriesForBody(body):
            ids.add(plant.RegisterCollisionGeometry(
                body, inspector.GetPoseInFrame(geometry), inspector.GetShape(geometry),
                f"seen_{int(geometry.get_value())}", ProximityProperties()))
    return ids


def set_collision_pairs(scene_graph, root_context, sight_lines=frozenset(),
                        visuals=frozenset()) -> bool:
    """Which pairs the clearance applies to: the plant's (less those already within CLEARANCE
    at the context's posture, a model's own overlaps), and every pair of a line of sight
    with another geometry (``visuals`` with none but those); False when no pair is left or
    Drake cannot compute the distance of some geometry (then no clearance is asked for)."""
    context = scene_graph.GetMyMutableContextFromRoot(root_context)
    manager = scene_graph.collision_filter_manager(context)
    every = GeometrySet(list(scene_graph.model_inspector().GetAllGeometryIds(Role.kProximity)))
    if visuals:
        manager.Apply(CollisionFilterDeclaration().ExcludeBetween(GeometrySet(list(visuals)),
                                                                  every))
    query = scene_graph.get_query_output_port().Eval(context)
    try:
        near = query.ComputeSignedDistancePairwiseClosestPoints(CLEARANCE)
    except RuntimeError:
        return False
    for pair in near:
        if pair.id_A not in sight_lines and pair.id_B not in sight_lines:
            manager.Apply(CollisionFilterDeclaration().ExcludeBetween(
                GeometrySet(pair.id_A), GeometrySet(pair.id_B)))
    if sight_lines:  # also the geometry welded to the camera's body, which the plant filters
        manager.Apply(CollisionFilterDeclaration().AllowBetween(
            GeometrySet(list(sight_lines)), every).ExcludeWithin(GeometrySet(list(sight_lines))))
    return bool(query.inspector().GetCollisionCandidates())
