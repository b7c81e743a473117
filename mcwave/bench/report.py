"""The targets, why a missed one is missed (from the measurements), and the README table."""


from .common import (
    EFFICIENCY_TARGET,
    MODELS,
    NOISE_OVER_CLEAN_TARGET,
    NOISY,
    SHORT,
    TARGETS,
    USER_NUMPY_RATIO_TARGET,
    _e,
)
from .ensemble import CHECKPOINT_SHARE, EFFICIENCY_TARGET_SHORT
from .mpi import BIG_BLOCK

# ----------------------------------------------------------------- targets and output


def targets(report):
    """Every target with its measurement and verdict."""
    k, ranks = report["kernels"], report["ranks"]
    rows = [{"name": f"{k[c]['label']}: engine, 1 rank (site updates/s)", "case": c,
             "measured": ranks[c]["rank1_per_s"], "target": TARGETS[c]} for c in NOISY if c in ranks]
    if "wave_noise" in ranks and "wave_clean" in ranks:
        rows.append({"name": "wave equation: engine with white noise / without noise", "case": "wave_noise",
                     "measured": ranks["wave_noise"]["rank1_per_s"] / ranks["wave_clean"]["rank1_per_s"],
                     "target": NOISE_OVER_CLEAN_TARGET})
    rows += [{"name": f"{k[c]['label']}: numba / user-written numpy", "case": c, "measured": k[c]["user_ratio"],
              "target": USER_NUMPY_RATIO_TARGET} for c in NOISY]
    for c, r in ranks.items():
        rows.append({"name": f"{k[c]['label']}: 2-rank efficiency", "case": c, "measured": r["efficiency"],
                     "target": EFFICIENCY_TARGET})
    e = report.get("ensemble")
    if e:
        rows.append({"name": "2-rank efficiency, ~5 ms blocks", "measured": e["efficiency"],
                     "target": EFFICIENCY_TARGET_SHORT})
    for r in rows:
        r["pass"] = bool(r["measured"] >= r["target"])
    if e:
        share = e["checkpoint_s"] / e["checkpoint_every_s"]
        rows.append({"name": "checkpoint: share of the interval", "measured": share, "target": CHECKPOINT_SHARE,
                     "pass": bool(share <= CHECKPOINT_SHARE)})
    return rows


def _fmt_target(x, name):
    if "share" in name:
        return f"{100 * x:.2f}%"
    if "efficiency" in name:
        return f"{100 * x:.0f}%"
    if "numpy" in name or "without noise" in name:
        return f"{x:.1f}x"
    return _e(x)


def _why(t, report):
    """A line naming what the measurements say limits a missed target."""
    lim = report["limits"]
    if "efficiency" in t["name"]:
        two = lim.get("two_cores", {})
        ranks = "; ".join(f"{SHORT[c]} {_e(r['rank1_per_s'])} on 1 rank, {_e(r['rank2_per_rank_per_s'])} per "
                          f"rank on 2" for c, r in report["ranks"].items())
        bare = "; ".join(f"{SHORT[c]} {100 * v['ratio']:.0f}%" for c, v in two.items() if c in SHORT)
        big = "; ".join(f"{SHORT[c]} {100 * r['big_block']['efficiency']:.0f}% at block {BIG_BLOCK} "
                        f"(a block of 64 takes {1e3 * r['block_s']:.0f} ms)"
                        for c, r in report["ranks"].items() if "big_block" in r)
        return (f"  why the 2-rank efficiency misses: per-rank rate {ranks}. Two bare kernel processes at once "
                f"reach {bare or '(not measured with --quick)'} of 2x (section 2): that share is the machine "
                f"(clock, shared cache, hypervisor, other load); the rest is the ranks' imbalance (each computes its "
                f"own groups, so the slower one sets the end) and the engine's own work per block (section 6): "
                f"{big} (section 4)")
    if "checkpoint" in t["name"]:
        return (f"  why {t['name']} misses: writing the checkpoint took {_fmt_target(t['measured'], t['name'])} of "
                f"the interval; on a loaded machine the file system and the other processes set that")
    case = t.get("case")
    k, r = report["kernels"][case], lim[case]
    if "numpy" in t["name"]:
        return (f"  why {t['name']} misses: the user-written numpy runs at {_e(k['user_numpy_per_s'])}/s, so 12x "
                f"needs {_e(USER_NUMPY_RATIO_TARGET * k['user_numpy_per_s'])}/s of the kernel, which is at "
                f"{_e(k['per_s'])}/s, {100 * r['of_bound']:.0f}% of its parts' bound (roofline, section 2: draws "
                f"alone {_e(lim['rng_per_s'])}/s, stencil alone {_e(r['stencil_alone_per_s'])}/s)")
    engine = report["ranks"].get(case, {}).get("rank1_per_s", float("nan"))
    return (f"  why {t['name']} misses: the kernel alone runs at {_e(k['per_s'])}/s (engine {_e(engine)}/s, "
            f"{100 * engine / k['per_s']:.0f}% of it), {100 * r['of_bound']:.0f}% of the faster of its parts "
            f"(draws alone {_e(lim['rng_per_s'])}/s, stencil alone {_e(r['stencil_alone_per_s'])}/s; no-overlap "
            f"sum {_e(r['sum_of_parts_per_s'])}/s; L2 bound {_e(r['l2_bound_per_s'])}/s at "
            f"{r['bytes_per_update']} B per update): roofline in section 2")


def readme_rows(report):
    """A markdown table of the headline numbers."""
    k, ranks, s = report["kernels"], report["ranks"], report["sizes"]
    pde = k.get("py_pde", {})
    caption = (f"Measured on this machine ({report['machine']['cpu']}, {report['machine']['cores']} cores), "
               f"float64, `mcwave bench{' --quick' if report['quick'] else ''}`: site updates per second per "
               f"core, kernels at width {s['width']}, batch {s['batch']}; user numpy: `default_rng().random((L, "
               f"B))` per layer and `np.roll` (mcwave/bench/baselines.py); py-pde: "
               + (f"{pde['py_pde']} `WavePDE`, {pde['solver']}, one realisation, no noise" if pde.get("per_s")
                  else pde.get("note", "-"))
               + f"; `mpirun` runs: width {s['engine_width']}, depth {s['engine_depth']}, batch 64, response at "
               f"4 depths.")
    head = ("| model | numba, 1 core | user numpy | numba / user numpy | numpy twin | py-pde | numba / py-pde "
            "| `mpirun -n 1` | `mpirun -n 2` (per rank) | efficiency | target |")
    rows = [caption, "", head, "|---|---|---|---|---|---|---|---|---|---|---|"]
    for c in MODELS:
        r = ranks.get(c)
        eng1 = _e(r["rank1_per_s"]) if r else "-"
        eng2 = f"{_e(r['rank2_per_s'])} ({_e(r['rank2_per_rank_per_s'])})" if r else "-"
        eff = f"{100 * r['efficiency']:.0f}%" if r else "-"
        wave = c.startswith("wave") and pde.get("per_s")
        goal = [f">= {_e(TARGETS[c])} engine" if c in TARGETS else "",
                f">= {NOISE_OVER_CLEAN_TARGET:g}x no noise" if c == "wave_noise" else "",
                f">= {USER_NUMPY_RATIO_TARGET:.0f}x user numpy" if c in NOISY else "", ">= 90% eff." if r else ""]
        vs_pde = f"{k[c]['per_s'] / pde['per_s']:.0f}x" if wave else "-"
        rows.append(f"| {k[c]['label']} | {_e(k[c]['per_s'])} | {_e(k[c]['user_numpy_per_s'])} | "
                    f"{k[c]['user_ratio']:.1f}x | {_e(k[c]['numpy_per_s'])} | {_e(pde['per_s']) if wave else '-'} | "
                    f"{vs_pde} | {eng1} | {eng2} | {eff} | {', '.join(g for g in goal if g)} |")
    st = report["startup"]
    comp = sum(v["first_call_s"] for c, v in k.items() if c != "py_pde")
    first = st["starts"].get("first (empty numba cache)")
    rows.append("")
    last = list(st["starts"].values())[-1]
    rows.append(f"Start-up of `mpirun -n 2 mcwave` with the numba cache warm: {last['to_first_realisation_s']:.1f} s "
                f"until simulating (launch {last['launch_s']:.1f} s, cache load {last['compile_s']:.1f} s); the "
                f"default scene then takes {last['total_s']:.1f} s in all ({last['run_s']:.1f} s simulating, "
                f"{last['after_s']:.1f} s estimates and file)"
                + (f". First start with an empty cache: compile {first['compile_s']:.1f} s, {first['total_s']:.1f} s "
                   f"in all" if first else "") + f". Kernel compile or cache load in the bench: {comp:.1f} s, not in "
                f"any rate.")
    return rows


def print_targets(out, report):
    """The targets table and, for each miss, why (printed by `out`)."""
    out.section("Targets (this 2-core machine, float64, noise on)", "")
    out.table(["target", "measured", "needed", ""],
               [[t["name"], _fmt_target(t["measured"], t["name"]), _fmt_target(t["target"], t["name"]),
                 "PASS" if t["pass"] else "MISS"] for t in report["targets"]])
    reasons = [_why(t, report) for t in report["targets"] if not t["pass"]]
    for r in dict.fromkeys(reasons):   # once each, in order
        out.line(r)
    out.line(f"bench took {report['bench_s']:.0f} s; load average at the end "
              f"{report['machine']['load_average_end']:.2f}")

def print_readme_table(out, report):
    """The README table of the headline numbers."""
    out.section("For the README (measured on this machine)", "")
    for row in readme_rows(report):
        print(row, file=out.stream)
    out.stream.flush()
