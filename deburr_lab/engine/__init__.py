"""The engine: a batch of profiles (a scan, a plan region, a sweep, one profile) through every stage
once - fit, orientation, epsilon, burr chains and test, r2, cutter placement - with compiled
backends where the model declares them (:mod:`deburr_lab.engine.backends`)."""
from deburr_lab.engine.batch import Batch
from deburr_lab.engine.options import MODEL_NAMES, Options, check_model_name
from deburr_lab.engine.profile import process_profile, process_scan, profile_seeds, run_scan
from deburr_lab.engine.results import JSON_KEYS, ProfileFailure, ProfileResult, ScanResult
from deburr_lab.engine.stages import run

__all__ = [
    'run',
    'run_scan',
    'process_profile',
    'process_scan',
    'profile_seeds',
    'Batch',
    'Options',
    'ScanResult',
    'ProfileResult',
    'ProfileFailure',
    'JSON_KEYS',
    'MODEL_NAMES',
    'check_model_name',
]
