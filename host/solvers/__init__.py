"""Pose from sweep angles: closed-form P3P for every candidate, Gauss–Newton on all angles, the
ambiguity decided by a previous pose or by extra sensors, and the paper's method as a reference.

Conventions (docs/architecture.md, docs/host.md): rotation R is object→base, position p is the
object origin in the base frame (with several stations, solve_pose_stations: the room frame), a sensor at s (object frame) is at R s + p. Covariances are 6×6
over (p, δθ): position in metres, then a small rotation vector δθ in the base frame
(R_true = exp([δθ]×) R), radians.
"""
from host.solvers.batch import PoseBatch, solve_poses
from host.solvers.pose import (METHODS, Candidate, PoseError, PoseFailure, PoseSolution, pose_distance,
                               solve_pose)
from host.solvers.prepared import constellation_arrays, faces_base
from host.solvers.refine import angle_jacobian
from host.solvers.stations import StationAngles, solve_pose_stations

__all__ = ["METHODS", "Candidate", "PoseBatch", "PoseError", "PoseFailure", "PoseSolution", "angle_jacobian",
           "StationAngles",
           "constellation_arrays", "faces_base", "pose_distance", "solve_pose", "solve_pose_stations", "solve_poses"]
