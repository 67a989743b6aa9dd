"""MR-damper identification (SPEC §8; thesis ch. 2 and appendix A).

Identifies the extended normalised Bouc–Wen model of §2,

    F = κ_x x + κ_ẋ ẋ + κ_w w,   ẇ = ρ(ẋ − σ|ẋ||w|^{n−1}w + (σ−1)ẋ|w|^n),

from constant-voltage force–displacement–velocity tests of a device under test
(by default the §2 model itself), fits its voltage functions, and validates the
result with the 1-norm error ε (eq. 2.22) under a fluctuating-voltage history.
The original two-term model (no κ_x) is provided for comparison.

Typical use::

    from mr_isolation_env.identification import identify_sweep, fit_voltage_functions
    sweep = identify_sweep()                 # thesis Table 2.3 shape
    params = fit_voltage_functions(sweep)    # a damper.DamperParameters

Units: kN, m, s; voltages normalised (1 = 10 V).

May import: :mod:`~mr_isolation_env.plant` (the damper model it identifies) and
:mod:`mr_isolation_env.atomic`. Never the simulator, the envs or a policy.
"""

from .appendix_a import AppendixAResult, DesignPoints, appendix_a_steps, local_fit
from .command import identify_command_impl, render, render_table, write_atomic
from .excitation import (
                         Excitation,
                         History,
                         add_measurement_noise,
                         last_cycle,
                         last_loading_phase,
                         lowpass,
                         plastic_samples,
                         reversals,
                         sinusoid,
                         synthetic_history,
                         t_wave,
)
from .kappa_x import (
                         KappaXEstimate,
                         Separation,
                         average_inclination,
                         estimate_kappa_x,
                         plastic_branch_separation,
)
from .plots import plot_force_comparison, plot_identification_steps, plot_parameters
from .procedure import (
                         DEFAULT_VOLTAGES,
                         RECORD_COLUMNS,
                         Device,
                         IdentificationRecord,
                         IdentificationResult,
                         Measurement,
                         ModelDevice,
                         check_voltages,
                         identify_at_voltage,
                         identify_from_measurements,
                         identify_sweep,
                         measure,
                         records_frame,
                         run_identification,
)
from .thesis_data import TABLE_2_3_MISPRINTS, compare_with_table, thesis_table_2_3
from .two_term import (
                         THESIS_TWO_TERM,
                         TwoTermDevice,
                         TwoTermParameters,
                         fit_two_term,
                         simulate_bouc_wen,
                         simulate_two_term,
)
from .validation import (
                         ModelComparison,
                         compare_models,
                         make_history,
                         model_force,
                         validation_error,
)
from .voltage_fit import (
                         fit_exponential,
                         fit_kappa_w,
                         fit_residuals,
                         fit_voltage_functions,
)
from .workflow import ValidationReport, identify_and_validate

__all__ = [
    "AppendixAResult", "DEFAULT_VOLTAGES", "DesignPoints", "Device", "Excitation", "History",
    "IdentificationRecord", "IdentificationResult", "KappaXEstimate", "Measurement",
    "ModelComparison", "ModelDevice", "RECORD_COLUMNS", "Separation", "TABLE_2_3_MISPRINTS",
    "THESIS_TWO_TERM", "TwoTermDevice", "TwoTermParameters", "ValidationReport",
    "add_measurement_noise", "appendix_a_steps", "average_inclination", "check_voltages",
    "compare_models", "compare_with_table", "estimate_kappa_x", "fit_exponential", "fit_kappa_w",
    "fit_residuals", "fit_two_term", "fit_voltage_functions", "identify_and_validate",
    "identify_at_voltage", "identify_command_impl", "identify_from_measurements",
    "identify_sweep", "last_cycle", "last_loading_phase", "local_fit", "lowpass", "make_history",
    "measure", "model_force", "plastic_branch_separation", "plastic_samples",
    "plot_force_comparison", "plot_identification_steps", "plot_parameters", "records_frame",
    "render", "render_table", "reversals", "run_identification", "simulate_bouc_wen",
    "simulate_two_term", "sinusoid", "synthetic_history", "t_wave", "thesis_table_2_3",
    "validation_error", "write_atomic",
]
