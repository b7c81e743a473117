"""Sandpile (2D wedge) stresses: closed forms, a depth-marching solver, Edwards' arching.

docs/physics.md section 7; seed equations bcc, osl, fpa, epe, ife. See each module's docstring:
``closed_form`` (exact BCC/OSL/FPA wedge stresses and their validity conditions), ``solver``
(a depth-marching finite-volume solver that does not use them, ``march_wedge`` its core on an
explicit grid with an optional random c0^2, the numpy twin of the engine's kernel, and the
active IFE solution by shooting), ``arching`` (Edwards' scalar arching, seed eq. epe).
"""
from .arching import arching_profile_nodiff, solve_arching
from .closed_form import (
                          base_load,
                          bcc_profile,
                          characteristic_slopes,
                          check_wedge,
                          fpa_centre,
                          fpa_params,
                          fpa_peak_x,
                          osl_cell_averages,
                          osl_profile,
                          osl_sxx,
                          slip_plane_c0sq,
                          yield_function,
)
from .solver import (
                          cell_slopes,
                          convergence_study,
                          fit_order,
                          ife_active_profile,
                          ife_active_similarity,
                          ife_sxx,
                          l1_error,
                          march_wedge,
                          solve_wedge,
                          wedge_edges,
)

__all__ = [
    "base_load", "bcc_profile", "characteristic_slopes", "check_wedge", "fpa_centre",
    "fpa_params", "fpa_peak_x", "osl_cell_averages", "osl_profile", "osl_sxx",
    "slip_plane_c0sq", "yield_function", "convergence_study", "fit_order", "l1_error",
    "solve_wedge", "march_wedge", "wedge_edges", "cell_slopes", "ife_active_profile",
    "ife_active_similarity", "ife_sxx",
    "arching_profile_nodiff", "solve_arching",
]
