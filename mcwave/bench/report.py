"""The targets, why a missed one is missed (from the measurements), and the README table."""


from .common import EFFICIENCY_TARGET, MODELS, SHORT, TARGETS, WAVE_NUMPY_RATIO_TARGET, _e
from .ensemble import CHECKPOINT_SHARE, EFFICIENCY_TARGET_SHORT
from .mpi import BIG_BLOCK

# ----------------------------------------------------------------- targets and output


def targets(report):
    """Every target with its measurement and verdict."""
    k, ranks = report["kernels"], report["ranks"]
    rows = [{"name": f"{k[c]['label']}: site updates/s/core", "measured": k[c]["per_s"], "target": TARGETS[c]}
            for c in ("wave_noise", "threeleg", "qmodel")]
    rows.append({"name": "wave equation with noise: numba / numpy", "measured": k["wave_noise"]["ratio"],
                 "target": WAVE_NUMPY_RATIO_TARGET})
    for c, r in ranks.items():
        rows.append({"name": f"{k[c]['label']}: 2-rank efficiency", "measured": r["efficiency"],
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
    if "numpy" in name:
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
    if "numpy" in t["name"]:
        k = report["kernels"]
        wide = lim.get("vector512", {}).get("wave_noise")
        return (f"  why {t['name']} misses: numpy computes the same counter hash, vectorised over whole arrays, "
                f"and the hash is half of the numba kernel's time: RNG alone numba/numpy "
                f"{lim['rng_per_s'] / lim['numpy_rng_per_s']:.1f}x, noise-free stencil numba/numpy "
                f"{k['wave_clean']['ratio']:.1f}x, the noisy kernel {k['wave_noise']['ratio']:.1f}x. The kernel "
                f"draws the noise into an array and then runs the stencil (two passes)"
                + (f"; 512-bit vectors make it {wide['speedup']:.2f}x faster than 256-bit (section 2)" if wide
                   else ""))
    if "checkpoint" in t["name"]:
        return (f"  why {t['name']} misses: writing the checkpoint took {_fmt_target(t['measured'], t['name'])} of "
                f"the interval; on a loaded machine the file system and the other processes set that")
    case = next(c for c in MODELS if report["kernels"][c]["label"] in t["name"])
    return (f"  why {t['name']} misses: {100 * lim[case]['rng_share']:.0f}% of its time is the random "
            f"numbers (RNG alone {_e(lim['rng_per_s'])}/s, stencil alone "
            f"{_e(lim[case]['stencil_alone_per_s'])}/s); see the batch scan and 512-bit rows in section 2")


def readme_rows(report):
    """A markdown table of the headline numbers."""
    k, ranks, s = report["kernels"], report["ranks"], report["sizes"]
    caption = (f"Measured on this machine ({report['machine']['cpu']}, {report['machine']['cores']} cores), "
               f"float64, `mcwave bench{' --quick' if report['quick'] else ''}`: site updates per second per "
               f"core, kernels at width {s['width']}, batch {s['batch']}; `mpirun` runs: width "
               f"{s['engine_width']}, depth {s['engine_depth']}, batch 64, response at 4 depths.")
    head = ("| model | numba, 1 core | numpy, 1 core | numba / numpy | `mpirun -n 1` | `mpirun -n 2` (per rank) "
            "| efficiency | target |")
    rows = [caption, "", head, "|---|---|---|---|---|---|---|---|"]
    for c in MODELS:
        r = ranks.get(c)
        eng1 = _e(r["rank1_per_s"]) if r else "-"
        eng2 = f"{_e(r['rank2_per_s'])} ({_e(r['rank2_per_rank_per_s'])})" if r else "-"
        eff = f"{100 * r['efficiency']:.0f}%" if r else "-"
        goal = [f">= {_e(TARGETS[c])}/core" if c in TARGETS else "", ">= 8x numpy" if c == "wave_noise" else "",
                ">= 90% eff." if r else ""]
        rows.append(f"| {k[c]['label']} | {_e(k[c]['per_s'])} | {_e(k[c]['numpy_per_s'])} | "
                    f"{k[c]['ratio']:.1f}x | {eng1} | {eng2} | {eff} | {', '.join(g for g in goal if g)} |")
    st = report["startup"]
    comp = sum(v["first_call_s"] for v in k.values())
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
