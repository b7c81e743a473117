"""Theory the Monte Carlo runs are compared with: exact results and perturbation theory.

Pure functions of numpy and scipy. Section numbers refer to docs/physics.md, E-numbers to its
table of exact results (section 5). Grid units throughout: x in sites (cells), depth in layers, so a
speed that mixes the two, like c0, is in cells per layer; ratios c_R/c0 are dimensionless.

Noise model of the wave equation (docs/physics.md sections 4.3, 6): v(x, t) with <v^2> = vbar2 and
Dhat(q, t) = Shat(q) g(t), where Shat is a spatial spectrum normalised so that
int dq/(2 pi) Shat = vbar2 and g(0) = 1 a time correlation. Second-order (Bourret) theory:

    c_R^2 / c0^2 = 1 - int dq/(2 pi) Shat(q) K(q),   K(q) = c0 q int_0^inf g(t) sin(c0 q t) dt
    Gamma        = (c0 / 2) int dq/(2 pi) Shat(q) M(q),   M(q) = c0^2 q int_0^inf t g(t) sin(c0 q t) dt

Gamma is the diffusive broadening of each ray peak, variance 2 Gamma H after depth H. It
comes from the O(k^2) imaginary part of the Bourret dispersion relation taken on shell
(omega = c0 k); see the derivation note in `gamma_bourret`.

The sandpile (section 7): `pile` (closed-form wedge stresses, characteristic slopes, limiter
names; the cone's hoop closures, its quadrature and the FPA cone in closed form), `arching`
(Edwards' scalar arching) and `pile_numerics` (the wedge and cone solver built on the numpy
march of mcwave/reference/pile.py, its convergence study, the cone's self-similar solution by
scipy, the active IFE solution) and `pile_ife` (the IFE limit states in principal-axis form: the
passive solution with its matching planes, and the comparison of both with BCC, section 7.9).
"""
from .arching import arching_profile_nodiff, solve_arching  # noqa: F401
from .bourret import (  # noqa: F401
    Spectrum,
    TimeCorrelation,
    bourret_gamma_kernel,
    bourret_speed_kernel,
    cR_bourret,
    gamma_bourret,
    spectrum_bandlimited,
    spectrum_cells,
    spectrum_lattice_cells,
    time_block,
    time_exponential,
    time_frozen,
    time_white,
)
from .continuum import (  # noqa: F401
    a_parameter,
    arctan_ratio,
    broadening_F,
    broadening_F_block,
    cR_block,
    cR_cells_block,
    cR_cells_exponential,
    cR_exponential,
    cR_frozen,
    cR_homogenised,
    gamma_broadening,
    gamma_cells_block,
    gamma_cells_exponential,
    in_range_cfl,
    in_range_wraparound,
    localisation_depth,
    mean_inverse_uniform,
    peak_variance_growth,
    second_order_valid,
    si_ratio,
    vbar2_uniform,
)
from .exact import (  # noqa: F401
    correlation_no_disorder,
    qmodel_beta,
    qmodel_mean,
    qmodel_P,
    qmodel_response,
    qmodel_two_point,
    qmodel_v2,
    side_peak_position,
    threeleg_c0,
    threeleg_dropped_c2,
    threeleg_dropped_response,
    threeleg_osl_rays,
    threeleg_pure_response,
    threeleg_second_moment,
    threeleg_third_moment,
    wave_noiseless_r1,
)
from .grid import (  # noqa: F401
    bourret_mean_response,
    cells_correlation,
    e10_shift_lattice,
    e10_shift_stationary,
    e10_window,
    leapfrog_kick_response,
)
from .meanfield import (  # noqa: F401
    mean_field_limit_density,
    mean_field_limit_survival,
    mean_field_log_moments,
    mean_field_share2,
    mean_field_v2,
    mean_field_v2_limit,
    moment_beta,
)
from .pile import (  # noqa: F401
    LIMITERS,
    base_load,
    bcc_profile,
    characteristic_slopes,
    characteristic_slopes_c0sq,
    check_wedge,
    cone_amplitude,
    cone_base_load,
    cone_centre,
    fpa_centre,
    fpa_cone_centre,
    fpa_cone_profile,
    fpa_params,
    fpa_peak_x,
    hoop_stress,
    osl_cell_averages,
    osl_profile,
    osl_sxx,
    slip_plane_c0sq,
    yield_function,
    yield_function_3d,
)
from .pile_ife import ife_bounds, ife_passive_profile, ife_passive_similarity, ife_wing  # noqa: F401
from .pile_numerics import (  # noqa: F401
    cone_cell_averages,
    cone_profile,
    cone_similarity,
    convergence_study,
    fit_order,
    ife_active_profile,
    ife_active_similarity,
    ife_sxx,
    l1_error,
    solve_wedge,
)
from .rays import block_truncation, moment_window, noise_moments, ray_transient, wave_ray_speed  # noqa: F401,E402
