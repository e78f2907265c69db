"""Build the FMUs and run each on its own with fmpy: the plant's free swing against the
free-cart pendulum's period, the controllers' initial forces against Remark 2.

    python examples/free_swing.py [--out DIR]

Prints the figures and writes build/plots/free_swing.png.
"""
import argparse
import math
import sys
from pathlib import Path

import matplotlib
matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
from fmpy import simulate_fmu  # noqa: E402

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))
import build_fmus  # noqa: E402
from crane import parameters  # noqa: E402
from crane.dynamics import energy  # noqa: E402


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", type=Path, default=build_fmus.PROJECT_ROOT / "build")
    args = parser.parse_args(argv)
    fmus = build_fmus.build_all(args.out / "fmus")

    p = parameters.TESTBED
    swing = simulate_fmu(fmus["CranePlant"], output_interval=0.005,
                         start_values={"theta0": 0.1, "F_r0": 0.0, "k_r": 0.0})
    t, theta_dot = swing["time"], swing["theta_dot"]
    down = np.nonzero((theta_dot[:-1] > 0) & (theta_dot[1:] <= 0))[0]
    maxima = t[down] + theta_dot[down] / (theta_dot[down] - theta_dot[down + 1]) * 0.005
    period = (maxima[-1] - maxima[0]) / (len(maxima) - 1)
    small = 2 * math.pi * math.sqrt(p["M"] * p["l"] / ((p["M"] + p["m"]) * p["g"]))
    E = np.array([energy(a, b, c, p["M"], p["m"], p["l"], p["g"])
                  for a, b, c in zip(swing["x_dot"], swing["theta"], swing["theta_dot"])])
    print("\nCranePlant, released from theta0 = 0.1 rad, F_a = 0, friction off (testbed masses):")
    print(f"  swing period            {period:.6f} s")
    print(f"  small-swing closed form {small:.6f} s  (ratio {period / small:.5f})")
    print(f"  energy drift over 20 s  {np.ptp(E) / E[0]:.2e} of {E[0]:.6f} J")

    print("\nControllers from rest, x_d = 0.6 m (testbed gains):")
    proposed = simulate_fmu(fmus["CraneController"], stop_time=0.1)["F"][-1]
    baseline = simulate_fmu(fmus["EnergyController"], stop_time=0.1)["F"][-1]
    print(f"  CraneController  F = {proposed:.6f} N  (Remark 2: alpha k_p M tanh(x_d) = {2.8 * 6.5 * math.tanh(0.6):.6f} N)")
    print(f"  EnergyController F = {baseline:.6f} N  (k_p x_d / (k_E + k_v) = {60 * 0.6 / 3.0:.6f} N)")

    plots = args.out / "plots"
    plots.mkdir(parents=True, exist_ok=True)
    figure, (top, bottom) = plt.subplots(2, 1, sharex=True, figsize=(8, 5))
    top.plot(t, np.degrees(swing["theta"]))
    top.set_ylabel("theta [deg]")
    top.set_title("CranePlant FMU: free swing from 0.1 rad (fmpy)")
    bottom.plot(t, swing["x"] * 1000)
    bottom.set_ylabel("x [mm]")
    bottom.set_xlabel("t [s]")
    for axis in (top, bottom):
        axis.grid(True)
    figure.tight_layout()
    figure.savefig(plots / "free_swing.png", dpi=120)
    print(f"\nplot: {plots / 'free_swing.png'}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
