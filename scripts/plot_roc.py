#!/usr/bin/python3
"""ROC plot of a `mapdiff train --curves DIR` folder (paper Fig. 6: threshold rules vs forest).

Usage: /usr/bin/python3 scripts/plot_roc.py DIR [OUT.png]

Reads DIR/train.json and the roc_*.csv files it names (threshold, precision, recall, fpr, tpr)
and writes OUT.png (default DIR/roc.png): one line per classifier, the forest's Youden point
marked. Exits 3 with one line on stderr when matplotlib is missing, 1 on a bad folder.
"""

import csv
import json
import os
import sys


def main():
    if len(sys.argv) not in (2, 3):
        print("usage: plot_roc.py DIR [OUT.png]", file=sys.stderr)
        return 1
    folder = sys.argv[1]
    out = sys.argv[2] if len(sys.argv) == 3 else os.path.join(folder, "roc.png")
    try:
        import matplotlib

        matplotlib.use("Agg")
        import matplotlib.pyplot as plt
    except ImportError:
        print(f"matplotlib is not installed for {sys.executable}", file=sys.stderr)
        return 3
    try:
        with open(os.path.join(folder, "train.json")) as f:
            meta = json.load(f)
    except (OSError, ValueError) as e:
        print(f"{folder}/train.json: {e}", file=sys.stderr)
        return 1
    fig, ax = plt.subplots(figsize=(5.5, 5))
    for c in meta["curves"]:
        fpr, tpr = [0.0], [0.0]
        with open(os.path.join(folder, c["file"]), newline="") as f:
            for row in csv.DictReader(f):
                fpr.append(float(row["fpr"]))
                tpr.append(float(row["tpr"]))
        ax.plot(fpr, tpr, label=f'{c["name"]} (AUC {c["auc"]:.3f})')
        if c["name"] == "forest":
            ax.plot([c["youden_fpr"]], [c["youden_tpr"]], "ko")
            ax.annotate(f'Youden, score {c["youden_threshold"]:.2f}',
                        (c["youden_fpr"], c["youden_tpr"]), textcoords="offset points",
                        xytext=(8, -14))
    ax.plot([0, 1], [0, 1], color="0.8", linestyle="--", linewidth=1)
    ax.set_xlabel("false positive rate (static clusters called dynamic)")
    ax.set_ylabel("true positive rate")
    ax.set_title(f'{meta["scenario"]}: clusters of test seeds {meta["test_seeds"]}')
    ax.legend(loc="lower right")
    ax.grid(alpha=0.3)
    fig.tight_layout()
    fig.savefig(out, dpi=110)
    print(out)
    return 0


if __name__ == "__main__":
    sys.exit(main())
