#!/usr/bin/env python3
"""Draws a `pbf-server validate huppert --csv FILE` run: r_N against t - t_v, log-log, with
Huppert's law r_N = 0.8939 (g V^3 / (3 nu))^(1/8) (t - t_v)^(1/8) and the free fit.

    python3 scripts/plot_huppert.py run.csv docs/huppert.png

Needs matplotlib (scripts/plot_huppert.sh installs it into target/pytools when missing).
"""
import sys

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402


def read(path):
    meta, rows = {}, []
    with open(path) as f:
        for line in f:
            if line.startswith("#"):
                words = line[1:].split()
                for key, value in zip(words[1::2] if words[0].endswith(":") else words[0::2],
                                      words[2::2] if words[0].endswith(":") else words[1::2]):
                    try:
                        meta[key] = float(value)
                    except ValueError:
                        pass
            elif line[0].isdigit():
                rows.append([float(x) for x in line.split(",")])
    return meta, rows


def main():
    if len(sys.argv) != 3:
        sys.exit("usage: plot_huppert.py RUN.csv OUT.png")
    meta, rows = read(sys.argv[1])
    origin = meta["one_eighth_origin"]
    t = [r[0] - origin for r in rows]
    radius = [r[1] for r in rows]
    front = [r[2] for r in rows]
    law = [meta["law_prefactor"] * x ** 0.125 for x in t]
    fit = [meta["fit_prefactor"] * (r[0] - meta["fit_origin"]) ** meta["fit_exponent"] for r in rows]
    fig, ax = plt.subplots(figsize=(7, 4.5), dpi=120)
    ax.loglog(t, radius, ".", ms=3, color="#c77d12", label="simulated $r_N$ (second moment)")
    ax.loglog(t, front, ".", ms=2, color="#888888", label="outermost particle")
    ax.loglog(t, law, "-", color="#1f4e9c",
              label=f"Huppert: {meta['law_prefactor']:.4f} $(t - t_v)^{{1/8}}$")
    ax.loglog(t, fit, "--", color="#2a8c3a",
              label=f"free fit: exponent {meta['fit_exponent']:.3f}")
    ax.axvline(meta["fit_from"] - origin, color="#999999", lw=0.8, ls=":")
    ax.text(meta["fit_from"] - origin, min(radius), " fitted from here", fontsize=8,
            color="#666666", va="bottom")
    ax.set_xlabel(f"$t - t_v$ (s), $t_v$ = {origin:.3f} s fitted at exponent 1/8")
    ax.set_ylabel("$r_N$ (m)")
    ax.set_title(f"Viscous spreading: {int(meta['particles'])} particles, "
                 f"{meta['viscosity']:g} Pa·s, V = {meta['volume']:.3g} m³")
    ax.grid(True, which="both", alpha=0.3)
    ax.legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(sys.argv[2])


if __name__ == "__main__":
    main()
