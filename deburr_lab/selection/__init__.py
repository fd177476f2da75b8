"""Model selection (paper Sec. 2.1 step 3, Fig. 3): R^2, the residual-plot criteria as statistics,
information criteria, the lowest adequate order, and segments of a section."""
from deburr_lab.selection.noise import estimate_noise, robust_scale
from deburr_lab.selection.residuals import (
    ResidualTests,
    adjusted_r_squared,
    durbin_watson,
    information_criteria,
    ljung_box,
    r_squared,
    residual_tests,
    runs_test,
)
from deburr_lab.selection.segments import split_segments
from deburr_lab.selection.select import Selection, format_table, select_model

__all__ = [
    'r_squared',
    'adjusted_r_squared',
    'information_criteria',
    'estimate_noise',
    'robust_scale',
    'runs_test',
    'durbin_watson',
    'ljung_box',
    'residual_tests',
    'ResidualTests',
    'select_model',
    'Selection',
    'split_segments',
    'format_table',
]
