"""Draws docs/img/dam_break_far_wall.png: the far wall's pressure of the
Marrone et al. (2011) dam break at De Courcy et al.'s (2024) four sensors,
mps-lab against their converged delta-SPH run (tests/data/), with Buchner's
(2002) measured record (docs/data/) beside the 160 mm sensor.

From the repository root (needs numpy and matplotlib):

    mps-lab --no-window --case cases/dam_break_marrone.toml --out out/marrone
    python3 docs/img/dam_break_far_wall.py out/marrone
"""
import math
import sys

import matplotlib
import numpy as np

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402

G, H = 9.81, 0.6
SCALE = math.sqrt(G / H)
RHO_G_H = 1000.0 * G * H
SENSORS = [  # (probe column, reference file, title, upper y limit)
    ("wall_6mm[Pa]", "decourcy2024_p1.csv", "P1, 6 mm", 3.0),
    ("wall_30mm[Pa]", "decourcy2024_p2.csv", "P2, 30 mm", 2.5),
    ("wall_60mm[Pa]", "decourcy2024_p3.csv", "P3, 60 mm", 2.0),
    ("wall_160mm[Pa]", "decourcy2024_p4.csv", "P4, 160 mm", 1.2),
]


def series(path):
    rows = [
        line.split(",")
        for line in open(path)
        if line[:1].isdigit() or line[:1] == "-"
    ]
    return np.array([float(r[0]) for r in rows]), np.array([float(r[1]) for r in rows])


def moving_mean(t, v, width):
    """Centred moving mean, each sample weighted by the time it stands for."""
    span = np.zeros(len(t))
    d = np.diff(t)
    span[1:] += d / 2
    span[:-1] += d / 2
    cs = np.concatenate([[0.0], np.cumsum(span * v)])
    cw = np.concatenate([[0.0], np.cumsum(span)])
    lo = np.searchsorted(t, t - width / 2, "left")
    hi = np.searchsorted(t, t + width / 2, "right")
    return (cs[hi] - cs[lo]) / np.maximum(cw[hi] - cw[lo], 1e-30)


def main(run):
    with open(f"{run}/probes.csv") as f:
        header = f.readline().strip().split(",")
    data = np.loadtxt(f"{run}/probes.csv", delimiter=",", skiprows=1)
    t = data[:, 0] * SCALE
    fig, axes = plt.subplots(2, 2, figsize=(11, 7), sharex=True)
    for ax, (column, reference, title, top) in zip(axes.flat, SENSORS):
        p = data[:, header.index(column)] / RHO_G_H
        ax.plot(t, p, color="tab:blue", alpha=0.25, lw=0.6, label="mps-lab H/40, raw")
        ax.plot(t, moving_mean(t, p, 0.02 * SCALE), color="tab:blue", lw=1.6,
                label="mps-lab, 20 ms moving mean")
        ax.plot(*series(f"tests/data/{reference}"), color="black", lw=1.3,
                label="De Courcy et al. (2024) δ-SPH, H/400")
        if column == "wall_160mm[Pa]":
            ax.plot(*series("docs/data/buchner2002_p1.csv"), "^", color="grey", ms=3,
                    label="Buchner (2002), measured, 'P1 at 0.16 m'")
        ax.axvspan(3.0, 5.0, color="0.93", zorder=0)
        ax.set_title("far wall, " + title)
        ax.set_xlim(2.0, 5.05)
        ax.set_ylim(-0.1, top)
        ax.set_ylabel("p / (ρgH)")
        ax.grid(alpha=0.3)
    for ax in axes[1]:
        ax.set_xlabel("t √(g/H)")
    axes[0, 0].legend(fontsize=8, loc="upper right")
    axes[1, 1].legend(fontsize=8, loc="upper left")
    fig.suptitle("Dam break (Marrone et al. 2011, H = 0.6 m): pressure on the far wall; "
                 "the test compares means over the shaded t√(g/H) ∈ [3, 5]", fontsize=10)
    fig.tight_layout()
    fig.savefig("docs/img/dam_break_far_wall.png", dpi=90)


if __name__ == "__main__":
    main(sys.argv[1])
