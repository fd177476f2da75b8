"""Robust fitting (paper Sec. 2.2): adaptive RANSAC/MSAC, the two-line corner of Fig. 13, head/tail
fits, and tracking a sweep of sections."""
from deburr_lab.fit.consensus import RansacResult, max_trials_for, ransac
from deburr_lab.fit.corner import CornerResult, fit_corner
from deburr_lab.fit.headtail import HeadTailResult, fit_head_tail
from deburr_lab.fit.threshold import THRESHOLD_FLOOR, estimate_threshold
from deburr_lab.fit.tracking import Tracker, TrackResult, track

__all__ = [
    'max_trials_for',
    'estimate_threshold',
    'RansacResult',
    'ransac',
    'CornerResult',
    'fit_corner',
    'HeadTailResult',
    'fit_head_tail',
    'Tracker',
    'TrackResult',
    'track',
    'THRESHOLD_FLOOR',
]
