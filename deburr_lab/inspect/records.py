"""What ``registration.json`` says about an inspection (the contract keys first)."""
import math

__all__ = ["registration_dict", "round_value"]


def round_value(v, digits=6):
    """``v`` rounded for a JSON file (None when not finite): byte-stable across platforms."""
    v = float(v)
    return None if not math.isfinite(v) else round(v, digits)


def registration_dict(result):
    """``registration.json`` content: the contract keys first, then the supporting numbers."""
    reg = result.registration
    return {
        "transform": [[round(float(v), 12) + 0.0 for v in row] for row in reg.transform],
        "fitness": round_value(reg.fitness), "rmse_mm": round_value(reg.rmse_mm), "method": reg.method,
        "converged": bool(reg.converged),
        "fitness_part": round_value(reg.fitness_part), "overlap": round_value(reg.overlap),
        "inliers": round_value(reg.inliers),
        "noise_sigma_mm": round_value(reg.sigma_mm), "ambiguity": round_value(reg.ambiguity),
        "candidates": reg.candidates,
        "reference": result.reference.kind, "max_distance_mm": round_value(result.max_distance),
        "sigma_mm": round_value(result.sigma_mm), "eps_mm": round_value(result.eps_mm),
        "n_points": int(len(result.scan)), "n_matched": int(result.matched.sum()),
        "n_burr_points": int(result.burr.sum()), "n_burrs": len(result.burrs),
    }
