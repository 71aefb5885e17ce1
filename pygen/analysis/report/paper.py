"""The paper's quoted values and the report's fixed choices (figure names, bands, the gust).

Every value in :data:`PAPER` is typed in from the paper (Section IV and the
abstract): data to compare against, always labelled as quoted in the document.
"""
from __future__ import annotations

from typing import Any

__all__ = ["PAPER", "FIGURES", "RECOVERY_BAND", "AXES", "S_BANDS", "T_BAND_CONT", "T_BAND_DISC", "GUST_START"]

#: Values quoted from the paper (Section IV and the abstract). Data to compare against.
PAPER: dict[str, Any] = {
    "gamma": 0.00567,
    "order": 7,
    "slope_S": (39.02, 35.68, 38.51),  # dB/dec, "slope starting in", Fig. 3
    "slope_T": (-39.99, -40.01, -42.06),  # dB/dec at high frequency, Fig. 4
    "vz_reach": 2.6,  # s, "achieving the reference velocity V_z in 2.6 seconds"
    "linear": {
        "overshoot": (1.0, 1.0, 0.8),  # m/s, vx vy vz
        "settling": (35.2, 37.7, 17.7),  # s, "settling time ... at +-2 %"
        "phi": (68.4, 29.9),  # deg, s
        "theta": (-67.6, 25.5),
    },
    "nonlinear": {
        "overshoot": (1.001, 0.9, 0.83),
        "settling": (35.1, 37.7, 17.6),
        "phi": (16.5, 26.6),
        "theta": (-13.9, 21.7),
    },
    "lqr_reduction": 0.5,  # abstract: "up to a 50% reduction in load oscillations compared to ... LQR"
}

#: The figure files a full report draws, in the order the document shows them.
FIGURES = (
    "fig3_sensitivity.png",
    "fig4_complementary.png",
    "fig_ks.png",
    "fig5_weighted.png",
    "fig6_7_linear.png",
    "fig8_9_nonlinear.png",
    "fig_lqr.png",
    "fig_monte_carlo.png",
    "fig_disturbance.png",
    "fig_shaping.png",
)

#: m/s: the velocity error below which a disturbance counts as rejected.
RECOVERY_BAND = 0.01
#: Axis letters, in the plant's input and output order.
AXES = "xyz"
#: rad/s: the bands of the low-frequency slope of S.
S_BANDS = ((1e-2, 1e-1), (1e-1, 1.0))
#: rad/s: the high-frequency slope of T on the continuous loop.
T_BAND_CONT = (1e2, 1e3)
#: rad/s: the same below Nyquist on the discrete loop (dt = 0.01).
T_BAND_DISC = (30.0, 300.0)
#: s: when the short gust of section 6 starts.
GUST_START = 5.0
