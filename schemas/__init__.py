"""Versioned pydantic v2 models: the one contract for HTTP (service/) and zenoh (robot_agent/).

Every model here is a boundary type; the planner never sees them. :mod:`schemas.mapping`
converts them to planner types and back, :mod:`schemas.export` writes their JSON Schemas.
"""

from schemas.common import SCHEMA_VERSION, XY, ErrorDetail, ErrorResponse
from schemas.messages import BeliefUpdate, Heartbeat, Observation, PlanAssignment, Pose
from schemas.plan import (
    Algorithm,
    AlgorithmInfo,
    PlanRequest,
    PlanResponse,
    StatsModel,
)
from schemas.problem import ContextSpec, ObjectiveSpec, ProblemSpec
from schemas.validate import ValidateRequest, ValidateResponse, ViolationModel

__all__ = [
    "SCHEMA_VERSION",
    "XY",
    "Algorithm",
    "AlgorithmInfo",
    "BeliefUpdate",
    "ContextSpec",
    "ErrorDetail",
    "ErrorResponse",
    "Heartbeat",
    "ObjectiveSpec",
    "Observation",
    "PlanAssignment",
    "PlanRequest",
    "PlanResponse",
    "Pose",
    "ProblemSpec",
    "StatsModel",
    "ValidateRequest",
    "ValidateResponse",
    "ViolationModel",
]
