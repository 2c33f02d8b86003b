#!/usr/bin/env python3
"""Load a hivc-bench campaign with pandas and redraw its mean-enhancement bar chart.

    python3 -m venv .venv && .venv/bin/pip install -r examples/requirements.txt
    .venv/bin/python examples/results.py runs/paper-table2-… --out bars.png

Reads only the campaign's results.csv (one row per run; docs/campaigns.md lists the
columns). Prints the valid runs' mean and peak enhancement per condition and mode, and
draws the mean as grouped bars with the paper's values as black ticks where the profile
has them. Invalid runs (aborted, skipped, held, incomplete, oscillating) carry no ratio
and are left out, as in the report.
"""

import argparse
import pathlib
import sys

import matplotlib

matplotlib.use("Agg")  # files only, no display
import matplotlib.pyplot as plt  # noqa: E402
import pandas as pd  # noqa: E402


def load(folder: pathlib.Path) -> pd.DataFrame:
    """The campaign's runs, one row each; absent values are NaN."""
    runs = pd.read_csv(folder / "results.csv")
    # `valid` is read as a bool column ("true"/"false"), ratios as floats
    return runs


def enhancement(runs: pd.DataFrame, which: str) -> pd.DataFrame:
    """The valid runs' `which` (mean/peak) enhancement in %, conditions by modes."""
    scored = runs[runs["valid"] & (runs["mode"] != "none")]
    return scored.pivot_table(
        index="disturbance_label",
        columns="mode",
        values=f"{which}_enhancement_pct",
        sort=False,
    )


def draw(runs: pd.DataFrame, out: pathlib.Path) -> None:
    mean = enhancement(runs, "mean")
    paper = (
        runs[runs["mode"] != "none"]
        .pivot_table(
            index="disturbance_label",
            columns="mode",
            values="paper_mean_pct",
            sort=False,
        )
        .reindex(index=mean.index, columns=mean.columns)
    )
    fig, ax = plt.subplots(figsize=(10, 5))
    width = 0.8 / max(len(mean.columns), 1)
    for k, mode in enumerate(mean.columns):
        x = [i + (k - (len(mean.columns) - 1) / 2) * width for i in range(len(mean))]
        ax.bar(x, mean[mode], width, label=mode)
        ax.scatter(x, paper[mode], marker="_", s=200, color="black", zorder=3)
    ax.set_xticks(range(len(mean)), mean.index, rotation=45, ha="right")
    ax.set_ylabel("mean |force error| enhancement (%)")
    ax.axhline(0, color="grey", linewidth=0.8)
    ax.legend(loc="upper left", bbox_to_anchor=(1.0, 1.0))  # outside the bars
    ax.set_title("enhancement per condition (black ticks: the paper)")
    fig.tight_layout()
    fig.savefig(out, dpi=100)


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("folder", type=pathlib.Path, help="a campaign's output folder")
    ap.add_argument("--out", type=pathlib.Path, help="where to draw the bars (PNG)")
    args = ap.parse_args()
    if not (args.folder / "results.csv").is_file():
        print(f"{args.folder}: no results.csv (not a campaign folder?)", file=sys.stderr)
        return 2
    runs = load(args.folder)
    invalid = runs[~runs["valid"]]
    print(f"{len(runs)} runs, {len(invalid)} invalid")
    for which in ["mean", "peak"]:
        print(f"\n{which} enhancement (%):")
        print(enhancement(runs, which).round(1).to_string())
    if args.out:
        draw(runs, args.out)
        print(f"\nbars: {args.out}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
