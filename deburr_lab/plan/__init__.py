"""Region plans: a curve model, threshold, epsilon, sensor and cutter per x-range of a section
(paper Sec. 2.1 step 2)."""
from deburr_lab.plan.fit import (
    PlanResult,
    RegionResult,
    ScanPlanResult,
    fit_scan_with_plan,
    fit_with_plan,
)
from deburr_lab.plan.regions import (
    AUTO,
    Region,
    RegionPlan,
    load_plan,
    plan_from_dict,
    plan_from_section,
    region_masks,
    save_plan,
    validate,
)

__all__ = [
    'Region',
    'RegionPlan',
    'RegionResult',
    'PlanResult',
    'ScanPlanResult',
    'load_plan',
    'save_plan',
    'plan_from_dict',
    'plan_from_section',
    'validate',
    'region_masks',
    'fit_with_plan',
    'fit_scan_with_plan',
    'AUTO',
]
