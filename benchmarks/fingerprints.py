"""Fingerprints of what a tree computes: region maps, labelled graphs, plans, one follow() run.

A refactor that must not change results is checked by running this under two trees and comparing
(each line is a sha256 prefix, or a no-plan message with its counts left out)::

    git worktree add /tmp/ref HEAD --detach
    PYTHONPATH=/tmp/ref .venv/bin/python benchmarks/fingerprints.py > /tmp/ref.json
    .venv/bin/python benchmarks/fingerprints.py > /tmp/new.json
    .venv/bin/python benchmarks/fingerprints.py --compare /tmp/ref.json /tmp/new.json

Covered: the regions (geometry WKB and every boundary piece) of the house, L-bracket, 20-gon and
kite; their transition graphs at mu 0 and 0.3 (every edge's data but the certificates' objects);
their frictionless plans from an unknown start (plan JSON, or the no-plan reason); the house's
exhaustive no-plan proof at mu 0.3; follow() through the house's double flush. About 20 s.
"""

from __future__ import annotations

import hashlib
import json
import re
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
PARTS = ["house", "l-bracket", "20-gon", "kite"]


def _sha(text: str | bytes) -> str:
    return hashlib.sha256(text.encode() if isinstance(text, str) else text).hexdigest()[:12]


def fingerprints() -> dict[str, str]:
    """The fingerprints of the tree ``palmopt`` is imported from."""
    import palmopt
    from palmopt.device import Device

    device, out = Device(), {}
    for name in PARTS:
        part = palmopt.load_part(ROOT / "examples" / "parts" / f"{name}.json")
        region_map = palmopt.regions(part, device, workers=1)
        h = hashlib.sha256()
        for label in sorted(region_map):
            region = region_map[label]
            h.update(label.encode() + region.geometry.wkb)
            for piece in region.pieces:
                h.update(repr(piece).encode())
        out[f"regions {name}"] = h.hexdigest()[:12]
        for mu in (0.0, 0.3):
            graph = palmopt.transition_graph(part, device, mu, region_map, calibration_deg=1.0)
            edges = sorted((u, v, sorted((k, repr(x)) for k, x in d.items() if k != "certificates")) for u, v, d in graph.edges(data=True))
            out[f"graph {name} mu {mu}"] = _sha(repr(edges))
        try:
            out[f"plan {name} mu 0"] = _sha(palmopt.plan(part, mu_max=0.0, region_map=region_map).to_json())
        except palmopt.NoPlanError as e:
            out[f"plan {name} mu 0"] = re.sub(r" \(\d+\)", "", str(e))  # the counts depend on the search's path
    try:
        palmopt.plan(palmopt.default_part(), mu_max=0.3)
        out["house mu 0.3"] = "a plan"
    except palmopt.NoPlanError as e:
        out["house mu 0.3"] = _sha(re.sub(r" \(\d+\)", "", str(e)))
    run = palmopt.follow(palmopt.default_part(), device, "R:0-1",
                         [device.configuration(61, 61), device.configuration(46, 36), device.configuration(10, 30)])
    out["follow house R:0-1"] = _sha(repr([(e.kind, e.before.label, e.after.label, e.at.as_deg()) for e in run.events]) + repr(run.final.theta))
    return out


def main(argv: list[str]) -> int:
    if argv[:1] == ["--compare"]:
        a, b = (json.loads(Path(p).read_text()) for p in argv[1:3])
        differ = [k for k in sorted(set(a) | set(b)) if a.get(k) != b.get(k)]
        print(f"{len(a)} fingerprints, {len(differ)} differ" + "".join(f"\n  {k}: {a.get(k)} -> {b.get(k)}" for k in differ))
        return 1 if differ else 0
    print(json.dumps(fingerprints(), indent=1))
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
