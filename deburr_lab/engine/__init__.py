"""The engine: one profile or a whole scan in, model, robust fit, burrs and cutter path out."""
from deburr_lab.engine.profile import (
    MODEL_NAMES,
    check_model_name,
    process_profile,
    process_scan,
    profile_seeds,
)
from deburr_lab.engine.results import JSON_KEYS, ProfileFailure, ProfileResult

__all__ = [
    'ProfileResult',
    'ProfileFailure',
    'process_profile',
    'process_scan',
    'profile_seeds',
    'JSON_KEYS',
    'MODEL_NAMES',
    'check_model_name',
]
