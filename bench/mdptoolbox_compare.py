#!/usr/bin/env python3
"""Yardstick for `rover solve`: mdptoolbox-hiive's finite-horizon backward
induction on the same mission flattened to an explicit MDP, side by side.

    python3 -m venv /tmp/mdptoolbox-venv && /tmp/mdptoolbox-venv/bin/pip install mdptoolbox-hiive
    cargo build --release
    /tmp/mdptoolbox-venv/bin/python bench/mdptoolbox_compare.py missions/risky.toml bench/missions/bench-*.toml

For each mission, in one run:
1. `rover bench compile --export-mdp FILE --mission M` writes the flattened MDP
   (the mission read by rover's one loader, so a module in the factored form, `quality`
   and `consumption` lists, is flattened as its product, which is what it means)
   (format and flattening in solver/src/mdp_export.rs: reachable decision
   states [i, l, q, r], completion rewards folded into the last level's actions, an end
   and a dead state). It is loaded into one scipy CSR matrix per action (int32
   indices: scipy's own choice for this size) and an (S, A) reward array. Not timed.
   CSR sparse matrices are the toolbox's fast path (`P[a].dot(V)`); a dense S x S
   matrix would not fit for any but toy instances.
2. The toolbox: `FiniteHorizon(P, R, 1.0, N, skip_check=True)` is built (not timed:
   its constructor only reshapes R), then `.run()` alone is timed, median of
   --tool-repeats runs, each on a fresh object.
3. rover: the whole `rover solve M --json` process (exec, start-up, mission parsing,
   discretisation, solve, output) timed from spawn to exit, median of --repeats runs;
   the child's CPU time (user + sys, both threads) is reported too.
4. The values at the initial state must agree to 1e-6 relative.
5. The exec floor: a program that does nothing (a static C one, or --floor) is spawned and
   timed the same way, between rover's runs (median). `ceiling_ratio`, the toolbox's
   time over it, bounds what any exec'd process can reach; where it is under the
   target, the `>=30x` column says `floor` instead of `NO` (`passes` stays false).

The toolbox keeps V as an S x (N+1) array and the policy as S x N int64, so its memory
grows with states x horizon. The script estimates it first and skips (and reports) an
instance that would not fit in --max-gb (default: 60 % of MemAvailable).

All timings on a shared machine are "loaded" unless it was otherwise idle; the load
average is printed with the results.
"""
import argparse
import contextlib
import io
import json
import os
import shutil
import statistics
import subprocess
import sys
import tempfile
import time

import numpy as np
import scipy
import scipy.sparse as sp

try:
    from hiive.mdptoolbox.mdp import FiniteHorizon
    import hiive.mdptoolbox as _tb

    TOOLBOX = getattr(_tb, "__version__", None)
except ImportError:  # pragma: no cover - explained to the user
    sys.exit("mdptoolbox-hiive is not installed: pip install mdptoolbox-hiive (in a venv)")


def toolbox_version():
    try:
        from importlib.metadata import version

        return version("mdptoolbox-hiive")
    except Exception:
        return TOOLBOX or "?"


def read_header(path):
    with open(path, "rb") as f:
        magic = f.read(8)
        if magic != b"RVRMDP2\0":
            raise SystemExit(f"{path}: not an RVRMDP2 file (magic {magic!r})")
        return [int(x) for x in np.frombuffer(f.read(32), dtype="<u8")]


def load_mdp(path):
    """CSR per action and an (S, A) reward array, straight from the file's arrays."""
    with open(path, "rb") as f:
        f.read(8)
        states, actions, horizon, initial = (int(x) for x in np.frombuffer(f.read(32), dtype="<u8"))
        P, nnz_total = [], 0
        for _ in range(actions):
            nnz = int(np.frombuffer(f.read(8), dtype="<u8")[0])
            indptr = np.fromfile(f, dtype="<i8", count=states + 1)
            indices = np.fromfile(f, dtype="<i4", count=nnz)
            data = np.fromfile(f, dtype="<f8", count=nnz)
            if nnz < 2**31:
                indptr = indptr.astype(np.int32)
            P.append(sp.csr_matrix((data, indices, indptr), shape=(states, states), copy=False))
            nnz_total += nnz
        R = np.fromfile(f, dtype="<f8", count=states * actions).reshape(states, actions)
    return P, R, horizon, initial, nnz_total


def toolbox_bytes(states, actions, horizon, nnz):
    """What the loaded matrices plus FiniteHorizon's own arrays need, roughly."""
    v = states * (horizon + 1) * 8  # V
    pol = states * horizon * 8  # policy (int64)
    csr = nnz * 12 + actions * (states + 1) * 4
    r = 2 * states * actions * 8  # R and the toolbox's per-action copies
    work = (actions + 3) * states * 8  # Q, the dot products, argmax/max
    return v + pol + csr + r + work


def mem_available():
    with open("/proc/meminfo") as f:
        for line in f:
            if line.startswith("MemAvailable:"):
                return int(line.split()[1]) * 1024
    return 0


def spawn_wall(argv):
    """Wall seconds of one process, from `Popen` to `wait4`, its output discarded."""
    t = time.perf_counter()
    p = subprocess.Popen(argv, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    os.wait4(p.pid, 0)
    return time.perf_counter() - t


def time_rover(rover, mission, repeats, floor_argv):
    """rover's runs, each next to one run of `floor_argv` (the exec floor: a process
    that does nothing, timed the same way in the same spell), in alternating order."""
    walls, cpus, value, out, floors = [], [], None, None, []
    for k in range(repeats):
        if k % 2 == 0:
            floors.append(spawn_wall(floor_argv))
        t = time.perf_counter()
        p = subprocess.Popen([rover, "solve", mission, "--json"], stdout=subprocess.PIPE, stderr=subprocess.PIPE)
        _, status, ru = os.wait4(p.pid, 0)
        walls.append(time.perf_counter() - t)
        stdout = p.stdout.read().decode()
        p.stdout.close()
        p.stderr.close()
        p.returncode = os.waitstatus_to_exitcode(status)
        if p.returncode != 0:
            raise SystemExit(f"rover solve {mission} failed with status {p.returncode}")
        cpus.append(ru.ru_utime + ru.ru_stime)
        out = json.loads(stdout)
        value = out["value"]
        if k % 2 == 1:
            floors.append(spawn_wall(floor_argv))
    i = sorted(range(len(walls)), key=lambda k: walls[k])[len(walls) // 2]
    return statistics.median(walls), cpus[i], value, out, walls, statistics.median(floors)


def do_nothing(d):
    """The fastest do-nothing program at hand: a static C one (no dynamic loader, as
    `rover` here), else `true` (dynamically linked: ~0.2 ms slower to start here)."""
    src, exe = os.path.join(d, "nop.c"), os.path.join(d, "nop")
    with open(src, "w") as f:
        f.write("int main(void) { return 0; }\n")
    cc = shutil.which("cc")
    if cc and subprocess.run([cc, "-O2", "-static", "-o", exe, src], capture_output=True).returncode == 0:
        return exe
    return shutil.which("true") or "/bin/true"


def time_toolbox(P, R, N, s0, repeats):
    times, value, cpu = [], None, []
    for _ in range(repeats):
        with contextlib.redirect_stdout(io.StringIO()):  # its gamma = 1 warning
            fh = FiniteHorizon(P, R, 1.0, N, skip_check=True)
        c = time.process_time()
        t = time.perf_counter()
        fh.run()
        times.append(time.perf_counter() - t)
        cpu.append(time.process_time() - c)
        value = float(fh.V[s0, 0])
        del fh
    i = sorted(range(len(times)), key=lambda k: times[k])[len(times) // 2]
    return statistics.median(times), cpu[i], value, times


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("missions", nargs="+")
    ap.add_argument("--rover", default=os.environ.get("ROVER", "target/release/rover"))
    ap.add_argument("--repeats", type=int, default=7, help="rover solve runs per mission (median)")
    ap.add_argument("--tool-repeats", type=int, default=3, help="toolbox runs per mission (median)")
    ap.add_argument("--max-gb", type=float, default=None, help="skip instances whose toolbox run needs more")
    ap.add_argument("--target", type=float, default=30.0, help="ratio the issue asks for")
    ap.add_argument("--floor", default=None,
                    help="a program that does nothing, timed beside rover: the exec floor"
                         " (default: `int main(){return 0;}` linked statically with cc, else `true`)")
    ap.add_argument("--json", action="store_true")
    args = ap.parse_args()
    floor_dir = tempfile.TemporaryDirectory()
    args.floor = args.floor or do_nothing(floor_dir.name)
    results = []
    for mission in args.missions:
        limit = args.max_gb * 2**30 if args.max_gb else 0.6 * mem_available()
        shape = json.loads(subprocess.run(
            [args.rover, "bench", "compile", "--export-mdp", "-", "--shape-only", "--mission", mission],
            check=True, capture_output=True, text=True).stdout)
        states, actions, horizon = shape["states"], shape["actions"], shape["horizon"]
        # Before exporting: V and the policy alone (S x N each) decide most cases.
        need = toolbox_bytes(states, actions, horizon, 0)
        row = {"mission": mission, "states": states, "actions": actions, "horizon": horizon}
        if need > limit:
            row["skipped"] = f"toolbox would need > {need / 2**30:.1f} GiB, limit {limit / 2**30:.1f} GiB"
            results.append(row)
            print(f"# {mission}: skipped, {row['skipped']}", file=sys.stderr)
            continue
        with tempfile.TemporaryDirectory(dir=os.environ.get("TMPDIR", "/tmp")) as d:
            mdp_file = os.path.join(d, "mdp.bin")
            subprocess.run([args.rover, "bench", "compile", "--export-mdp", mdp_file, "--mission", mission],
                           check=True, stderr=subprocess.DEVNULL)
            nnz_est = (os.path.getsize(mdp_file) - 40 - states * actions * 8 - actions * (8 + 8 * (states + 1))) // 12
            need = toolbox_bytes(states, actions, horizon, nnz_est)
            row.update({"transitions": int(nnz_est), "toolbox_bytes_estimate": int(need)})
            if need > limit:
                row["skipped"] = f"toolbox would need ~{need / 2**30:.1f} GiB, limit {limit / 2**30:.1f} GiB"
                results.append(row)
                print(f"# {mission}: skipped, {row['skipped']}", file=sys.stderr)
                continue
            P, R, N, s0, nnz = load_mdp(mdp_file)
        tool_s, tool_cpu, tool_value, tool_all = time_toolbox(P, R, N, s0, args.tool_repeats)
        del P, R
        rover_s, rover_cpu, rover_value, rover_out, rover_all, floor_s = time_rover(
            args.rover, mission, args.repeats, [args.floor])
        agree = abs(tool_value - rover_value) <= 1e-6 * max(1.0, abs(rover_value))
        row.update({
            "transitions": nnz,
            "mdptoolbox_solve_s": tool_s, "mdptoolbox_cpu_s": tool_cpu, "mdptoolbox_runs_s": tool_all,
            "rover_process_s": rover_s, "rover_process_cpu_s": rover_cpu, "rover_runs_s": rover_all,
            "rover_solver_s": rover_out.get("seconds"), "decision_states": rover_out.get("states"),
            "ratio": tool_s / rover_s, "ratio_cpu": tool_cpu / rover_cpu if rover_cpu > 0 else None,
            "passes": tool_s / rover_s >= args.target and agree,
            # No exec'd process beats the toolbox by more than this ceiling: a row under
            # the target here cannot pass, whatever the solver does.
            "exec_floor_s": floor_s, "ceiling_ratio": tool_s / floor_s,
            "target_reachable": tool_s / floor_s >= args.target,
            "mdptoolbox_value": tool_value, "rover_value": rover_value, "values_agree": agree,
        })
        results.append(row)
        print(f"# {mission}: toolbox {tool_s:.4f} s (cpu {tool_cpu:.4f}), rover {rover_s:.4f} s (cpu {rover_cpu:.4f}),"
              f" {tool_s / rover_s:.1f}x wall, {row['ratio_cpu'] or 0:.1f}x cpu;"
              f" exec floor {floor_s * 1e3:.2f} ms, ceiling {tool_s / floor_s:.1f}x", file=sys.stderr)
    env = {"mdptoolbox_hiive": toolbox_version(), "numpy": np.__version__, "scipy": scipy.__version__,
           "python": sys.version.split()[0], "loadavg": open("/proc/loadavg").read().strip(),
           "rover_repeats": args.repeats, "tool_repeats": args.tool_repeats, "target_ratio": args.target,
           "exec_floor_program": "static C do-nothing" if args.floor.startswith(floor_dir.name) else args.floor}
    if args.json:
        print(json.dumps({"results": results, "env": env}))
    else:
        print(f"mdptoolbox-hiive {env['mdptoolbox_hiive']}, numpy {env['numpy']}, scipy {env['scipy']}; "
              f"medians of {args.tool_repeats} toolbox / {args.repeats} rover runs; load average {env['loadavg']}")
        print(f"{'mission':<36} {'MDP states':>10} {'N':>4} {'nnz':>11} {'toolbox s':>10} {'rover s':>9}"
              f" {'rover cpu':>9} {'ratio':>8} {'cpu ratio':>9} {'ceiling':>8}  {'>=' + str(int(args.target)) + 'x':<5} values")
        for r in results:
            if "skipped" in r:
                print(f"{r['mission']:<36} {r['states']:>10} {r['horizon']:>4} {r['transitions']:>11}  skipped: {r['skipped']}")
                continue
            print(f"{r['mission']:<36} {r['states']:>10} {r['horizon']:>4} {r['transitions']:>11} "
                  f"{r['mdptoolbox_solve_s']:>10.4f} {r['rover_process_s']:>9.4f} {r['rover_process_cpu_s']:>9.4f} "
                  f"{r['ratio']:>7.1f}x {r['ratio_cpu'] or 0:>8.1f}x {r['ceiling_ratio']:>7.1f}x  "
                  f"{'yes' if r['passes'] else 'NO' if r['target_reachable'] else 'floor':<5} "
                  f"{r['mdptoolbox_value']:.9g} vs {r['rover_value']:.9g} {'agree' if r['values_agree'] else 'DIFFER'}")
    return 0 if all(r.get("values_agree", True) for r in results) else 1


if __name__ == "__main__":
    sys.exit(main())
