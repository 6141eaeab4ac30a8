#!/usr/bin/env python3
"""Yardstick for `rover solve`: mdptoolbox-hiive's finite-horizon backward induction
on the same mission flattened to an explicit MDP (issue 3).

    pip install mdptoolbox-hiive
    cargo build --release
    rover bench compile --out target/bench-compile      # writes figure2-unit*.toml
    python3 bench/mdptoolbox_compare.py target/bench-compile/figure2-unit10.toml missions/picture-demo.toml

For each mission: `rover bench compile --export-mdp FILE --mission M` writes the
flattened MDP (format in compiler/src/bench/mdp_export.rs); this script loads it into
scipy CSR matrices (not timed), times `FiniteHorizon(P, R, 1.0, N).run()` alone (the
toolbox's solve step), times the whole `rover solve M --json` process (start-up, file
parsing and solving included), checks that both values agree to 1e-6 relative, and
prints the ratio. Each time is the median of --repeats runs.
"""
import argparse
import json
import os
import statistics
import subprocess
import sys
import tempfile
import time

import numpy as np
import scipy.sparse as sp
from hiive.mdptoolbox.mdp import FiniteHorizon


def load_mdp(path):
    with open(path, "rb") as f:
        magic = f.read(8)
        assert magic == b"RVRMDP1\0", magic
        states, actions, horizon, initial, nnz = np.frombuffer(f.read(40), dtype="<u8")
        rec = np.dtype([("a", "<u4"), ("s", "<u4"), ("t", "<u4"), ("p", "<f8")])
        tr = np.frombuffer(f.read(int(nnz) * rec.itemsize), dtype=rec)
        rewards = np.frombuffer(f.read(int(states * actions) * 8), dtype="<f8").reshape(int(states), int(actions))
    P = []
    for a in range(int(actions)):
        sel = tr[tr["a"] == a]
        P.append(sp.csr_matrix((sel["p"], (sel["s"], sel["t"])), shape=(int(states), int(states))))
    return P, np.array(rewards), int(horizon), int(initial), int(nnz)


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("missions", nargs="+")
    ap.add_argument("--rover", default=os.environ.get("ROVER", "target/release/rover"))
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--json", action="store_true")
    args = ap.parse_args()
    results = []
    for mission in args.missions:
        with tempfile.TemporaryDirectory() as d:
            mdp_file = os.path.join(d, "mdp.bin")
            subprocess.run([args.rover, "bench", "compile", "--export-mdp", mdp_file, "--mission", mission],
                           check=True, stderr=subprocess.DEVNULL)
            P, R, N, s0, nnz = load_mdp(mdp_file)
        tool_times, tool_value = [], None
        for _ in range(args.repeats):
            fh = FiniteHorizon(P, R, 1.0, N, skip_check=True)
            t = time.perf_counter()
            fh.run()
            tool_times.append(time.perf_counter() - t)
            tool_value = float(fh.V[s0, 0])
        rover_times, rover_value = [], None
        for _ in range(args.repeats):
            t = time.perf_counter()
            out = subprocess.run([args.rover, "solve", mission, "--json"], check=True, capture_output=True, text=True)
            rover_times.append(time.perf_counter() - t)
            rover_value = json.loads(out.stdout)["value"]
        tool_s, rover_s = statistics.median(tool_times), statistics.median(rover_times)
        agree = abs(tool_value - rover_value) <= 1e-6 * max(1.0, abs(rover_value))
        results.append({
            "mission": mission, "states": P[0].shape[0], "actions": len(P), "horizon": N, "transitions": nnz,
            "mdptoolbox_solve_s": tool_s, "rover_process_s": rover_s, "ratio": tool_s / rover_s,
            "mdptoolbox_value": tool_value, "rover_value": rover_value, "values_agree": agree,
        })
    if args.json:
        print(json.dumps(results))
    else:
        print(f"{'mission':<44} {'MDP states':>10} {'nnz':>10} {'toolbox s':>10} {'rover s':>9} {'ratio':>8}  values")
        for r in results:
            print(f"{r['mission']:<44} {r['states']:>10} {r['transitions']:>10} {r['mdptoolbox_solve_s']:>10.4f} "
                  f"{r['rover_process_s']:>9.4f} {r['ratio']:>7.1f}x  {r['mdptoolbox_value']:.9g} vs {r['rover_value']:.9g}"
                  f" {'agree' if r['values_agree'] else 'DIFFER'}")
    return 0 if all(r["values_agree"] for r in results) else 1


if __name__ == "__main__":
    sys.exit(main())
