"""symfdi: design state observers and fault-detection observers offline.

Notation follows the seeds and docs/spec.md, docs/design-file.md: A, B, C, D,
E_d (unknown inputs), E_f (faults); observer matrices L, P, F, T, K, H, G_l,
G_n, P_0.
"""

__version__ = "0.1.0"

__all__ = ["__version__", "load_spec", "plant_from_equations", "plant_from_matrices",
           "builtin_plant", "check", "design", "simulate", "monte_carlo", "write_design",
           "load_design", "load_scheduled",
           "to_control", "register_kind", "ObserverKind", "threshold_for_rate", "false_alarm_rate",
           "detection_delays", "dlqr", "analyze", "sweep", "schedule",
           "sensitivities", "WeakenedDesignWarning"]

# Imported on first use (module-level __getattr__, PEP 562), so that
# ``import symfdi`` stays light.
_LAZY = {
    **{name: ("symfdi.api", name) for name in (
        "load_spec", "plant_from_equations", "plant_from_matrices", "builtin_plant",
        "check", "design", "simulate", "monte_carlo", "write_design", "analyze", "sweep",
        "schedule", "sensitivities")},
    "load_design": ("symfdi.export", "load_design"),
    "load_scheduled": ("symfdi.scheduling.load", "load_scheduled"),
    "to_control": ("symfdi.export.control", "to_control"),
    "register_kind": ("symfdi.observers", "register_kind"),
    "ObserverKind": ("symfdi.observers", "ObserverKind"),
    # fault-decision helpers for studies beyond one simulated run
    "threshold_for_rate": ("symfdi.simulation.residuals", "threshold_for_rate"),
    "false_alarm_rate": ("symfdi.simulation.residuals", "false_alarm_rate"),
    "detection_delays": ("symfdi.simulation.residuals", "detection_delays"),
    "dlqr": ("symfdi.simulation.control", "dlqr"),
    # a design that is weakened or degraded says so with this warning (Design.warnings)
    "WeakenedDesignWarning": ("symfdi.errors", "WeakenedDesignWarning"),
}


def __getattr__(name):
    try:
        module, attr = _LAZY[name]
    except KeyError:
        raise AttributeError(f"module 'symfdi' has no attribute {name!r}") from None
    import importlib

    value = getattr(importlib.import_module(module), attr)
    globals()[name] = value
    return value


def __dir__():
    return sorted(set(globals()) | set(_LAZY))
