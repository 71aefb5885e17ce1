"""
A Monte Carlo over payload and cable
====================================

``pygen.monte_carlo`` flies the design's C on sampled plants: payload mass ``U(0.1, 0.4)`` kg,
cable length ``U(1.5, 2.5)`` m, drag within +-50 %, each through the ``wind`` scenario with its
own seed, on a local ``dask.distributed`` cluster. A seed gives the same outcomes for any number
of workers. 24 samples keep this page quick; ``pygen report`` flies thousands.

The workers are new processes started by ``multiprocessing``'s *spawn*, which imports the
script that started them again: in a script, the campaign and all that uses it sit under
``if __name__ == "__main__":`` (in a notebook nothing is needed).
"""
import matplotlib.pyplot as plt

import pygen

if __name__ == "__main__":
    d = pygen.design()
    mc = pygen.monte_carlo(d, n=24, seed=7, jobs=2)
    print(f"{mc.n} samples: {mc.fraction_stable:.0%} stable, {mc.fraction_tracking:.0%} tracking")
    print("peak swing percentiles (5, 50, 95, 100):", [round(v, 2) for v in mc.summary()["peak_swing_deg_pct"]])

    # swing against payload and cable
    fig, ax = plt.subplots(figsize=(7, 4), layout="constrained")
    sc = ax.scatter(mc.column("m_L"), mc.column("L"), c=mc.column("peak_swing_deg"), s=60, cmap="viridis")
    fig.colorbar(sc, ax=ax, label="peak swing [deg]")
    ax.set_xlabel("payload mass $m_L$ [kg]")
    ax.set_ylabel("cable length $L$ [m]")
    ax.set_title("wind scenario, default design")
