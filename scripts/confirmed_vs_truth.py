#!/usr/bin/python3
"""Confirmed changes of `mapdiff sequence` (summary.json) against a simulated scene's truth:
per direction, how many confirmed clusters touch (0.1 m margin) a true change of the same kind
(appearing: the current box of an appeared or moved object; disappearing: the reference box of a
removed or moved object), and how many true changes some confirmed cluster touches.
Usage: scripts/confirmed_vs_truth.py SCENE/truth.json OUT/summary.json [more summary.json ...]"""
import json
import sys


def touches(lo, hi, box, margin=0.1):
    return all(lo[k] - margin <= box["max"][k] and hi[k] + margin >= box["min"][k] for k in range(3))


def main():
    truth = json.load(open(sys.argv[1]))
    kinds = {
        "appearing": [o["current_box"] for o in truth["objects"]
                      if o["current_box"] and o["kind"] in ("appeared", "moved")],
        "disappearing": [o["reference_box"] for o in truth["objects"]
                         if o["reference_box"] and o["kind"] in ("removed", "moved")],
    }
    for path in sys.argv[2:]:
        confirmed = json.load(open(path))["changes"]["confirmed"]
        parts = []
        for direction, boxes in kinds.items():
            mine = [c for c in confirmed if c["direction"] == direction]
            correct = sum(any(touches(c["box_min"], c["box_max"], b) for b in boxes) for c in mine)
            found = sum(any(touches(c["box_min"], c["box_max"], b) for c in mine) for b in boxes)
            parts.append("%s: %d confirmed, %d false, true changes touched %d/%d"
                         % (direction, len(mine), len(mine) - correct, found, len(boxes)))
        print(path, " | ".join(parts))


if __name__ == "__main__":
    main()
