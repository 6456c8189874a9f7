"""Steering laws behind one interface (:class:`Controller`)."""

from .base import Controller, Observation, Status, SteeringCommand
from .optimal_predictive import OptimalPredictive, OptimalPredictiveParams, horizon_sums

__all__ = [
    "Controller",
    "Observation",
    "Status",
    "SteeringCommand",
    "OptimalPredictive",
    "OptimalPredictiveParams",
    "horizon_sums",
]
