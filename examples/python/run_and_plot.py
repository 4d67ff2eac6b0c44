"""Run fig10 (the burr wall) from Python and plot the contact force f(t) from ``run.data``.

    python examples/python/run_and_plot.py [--out fig10_force.png]

1. ``forcetrack.run`` simulates the scenario as ``forcetrack run`` does (no files written);
2. ``run.data`` holds the CSV's columns as numpy arrays (``t_s``, ``f_n``, ``f_d_n``, …);
3. matplotlib (the Agg backend: no display needed) draws f and f_d and saves a PNG.
"""

import argparse
import pathlib

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402

import forcetrack  # noqa: E402

ROOT = pathlib.Path(__file__).resolve().parents[2]


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", default="out/python/fig10_force.png", help="the PNG to write")
    parser.add_argument("--duration", type=float, default=None, help="simulate only SECONDS")
    args = parser.parse_args()

    run = forcetrack.run(ROOT / "assets/scenarios/fig10.toml", duration=args.duration)
    t, f, f_d = run.data["t_s"], run.data["f_n"], run.data["f_d_n"]

    fig, (top, bottom) = plt.subplots(2, 1, sharex=True, figsize=(9, 5))
    top.plot(t, f, label="f (measured)")
    top.plot(t, f_d, "--", label="f_d")
    top.set_ylabel("force [N]")
    top.legend()
    bottom.plot(t, f_d - f)
    bottom.set_ylabel("e_f [N]")
    bottom.set_xlabel("t [s]")
    s = run.summary
    top.set_title(
        f"{s['scenario']}: max |e_f| in motion {s['max_force_error_motion_n']:.3g} N, "
        f"RMS {s['rms_force_error_motion_n']:.3g} N"
    )
    out = pathlib.Path(args.out)
    out.parent.mkdir(parents=True, exist_ok=True)
    fig.tight_layout()
    fig.savefig(out, dpi=100)
    print(f"{s['scenario']}: complete={run.complete}, {len(t)} rows; figure: {out}")


if __name__ == "__main__":
    main()
