"""The test tiers and markers, as data: which module is in which tier, which tests need what.

Tiers (one per module, the highest its tests reach):

- ``unit``: no FMU is built or stepped (descriptions, the designer, code generators, the hand
  derivation, metrics, results, the layers);
- ``fmu``: FMUs are built and stepped one at a time or as a pair at the FMI level (model
  descriptions, states, runtimes, binaries);
- ``integration``: closed loops through the master (scenarios, laws, sweeps, certificates);
- ``system``: the command line end to end, external engines, processes and signals.

Markers beside the tier: ``native`` (a C compiler and CMake), ``design`` (sympy designs),
``valgrind`` (memory checks), ``interop`` (other FMI engines and hosts), ``smoke`` (the one
closed loop the floors' venv runs beside the unit tier). ``conftest.py`` applies them; a test
module missing from :data:`TIERS` fails the collection.
"""

TIERS = {
    "unit": ("test_adaptive", "test_ball_and_beam", "test_cart_pole", "test_cart_pole_pfl",
             "test_cart_pole_physical", "test_ccodegen", "test_codegen", "test_codegen_source",
             "test_contract",
             "test_controller_package", "test_design", "test_docs_match_code", "test_floors",
             "test_hand_plant", "test_integral_action", "test_kinetic_reduction",
             "test_layers", "test_metrics", "test_mutation", "test_numerical_designs", "test_plant_model",
             "test_regressors", "test_results", "test_runtime", "test_symbolic",
             "test_system_refusals", "test_systems",
             "test_tora", "test_tiers", "test_tuning"),
    "fmu": ("test_build", "test_design_cache", "test_design_inputs", "test_exit", "test_fmi3",
            "test_fmu_state", "test_fmus", "test_generated", "test_glibc_versions",
            "test_metadata", "test_mq_runtimes", "test_native", "test_units",
            "test_windows_binaries"),
    "integration": ("test_ball_and_beam_closed_loop", "test_bench", "test_cart_pole_closed_loop",
                    "test_cart_poles_closed_loop",
                    "test_certificate", "test_cosim", "test_figures", "test_inertia_law",
                    "test_inertia_law_class", "test_loop", "test_mq_energy", "test_native_loop", "test_numerical_closed_loop",
                    "test_robustness", "test_scenarios", "test_sweep",
                    "test_systems_closed_loop", "test_tora_closed_loop",
                    "test_velocity_inputs"),
    "system": ("test_cli", "test_family_worked_example", "test_interop", "test_interrupt",
               "test_mq_worked_example",
               "test_report", "test_runner", "test_workdir"),
}

#: Fixtures that build FMUs: a test of the unit tier may not use them.
FMU_FIXTURES = frozenset({"fmus", "fmus3", "native_fmus", "native_fmus3", "native_pairs",
                          "any_fmus", "described_fmus"})
NATIVE_FIXTURES = frozenset({"native_fmus", "native_fmus3", "native_pairs"})

#: Markers by module (every test of the module) ...
MODULE_MARKERS = {
    "native": ("test_ccodegen", "test_exit", "test_glibc_versions", "test_native",
               "test_native_loop", "test_numerical_closed_loop", "test_numerical_designs",
               "test_runtime", "test_windows_binaries"),
    "design": ("test_ball_and_beam", "test_cart_pole", "test_cart_pole_pfl",
               "test_cart_pole_physical", "test_codegen", "test_codegen_source",
               "test_controller_package",
               "test_design", "test_design_cache", "test_design_inputs", "test_generated",
               "test_family_worked_example", "test_kinetic_reduction", "test_mq_worked_example",
               "test_numerical_closed_loop", "test_numerical_designs", "test_plant_model",
               "test_runtime", "test_symbolic", "test_system_refusals", "test_systems", "test_tora",
               "test_tuning",
               "test_units", "test_velocity_inputs"),
    "interop": ("test_interop", "test_windows_binaries"),
}
#: ... and by test name (a substring of the node id).
NAME_MARKERS = {
    "valgrind": ("has_no_memory_error", "without_a_use_after_free", "valgrind_sees"),
    "interop": ("libcosim", "ecos"),
    "smoke": ("test_cosim.py::test_sim2_adaptive_converges_and_theta_hat_tends_to_A",),
}

MARKERS = ("unit", "fmu", "integration", "system", "native", "design", "valgrind", "interop",
           "smoke")


def tier_of(module):
    """The tier of a test module (its name without ``.py``), or None."""
    return next((tier for tier, modules in TIERS.items() if module in modules), None)


def markers_of(module, nodeid, fixtures):
    """The marker names of one test: its module's tier, then the other markers."""
    out = [tier_of(module)]
    out += [m for m, modules in MODULE_MARKERS.items() if module in modules]
    out += [m for m, names in NAME_MARKERS.items() if any(n in nodeid for n in names)]
    if NATIVE_FIXTURES & set(fixtures):
        out.append("native")
    return sorted(set(out), key=out.index)
