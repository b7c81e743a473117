"""Section 3: through the engine, what an effect or observable a scene does not ask for
costs, and two loads in one pass against two scenes."""
import re
import time

from .common import CASES, POINT_WIDTH, _e, scene_text

# ----------------------------------------------------------------- 3. only what is asked


def _block_timer(plan):
    """fn() -> seconds of plan.compute_block(0): realisations of one block, observables included."""
    def once():
        t = time.perf_counter()
        plan.compute_block(0)
        return time.perf_counter() - t
    return once


def _kernel_timer(plan, batch):
    """fn() -> seconds of the kernels alone, for the channels of `plan`, on one batch."""
    from ..plan import Batch

    b = Batch(plan, 0, batch)
    tops = {k: plan.top_row(c, 0, batch) for c, k in plan.channel_index.items()}

    def once():
        for k, top in tops.items():
            plan.model.set_top(b.state, k, top)
        t = time.perf_counter()
        plan.model.advance(b.state, plan.gravity, 0, 0, plan.n_layers)
        return time.perf_counter() - t
    return once


def _engine_scene(sizes, case, load, observables):
    from ..scene import parse_scene

    d = sizes.engine_depth
    block = sizes.engine_block
    kind = re.search(r'kind = "(\w+)"', CASES[case][1]).group(1)
    if "point" in load and kind in POINT_WIDTH:
        load += f"\npoint_width = {POINT_WIDTH[kind]}"
    text = scene_text(CASES[case][1], sizes.engine_width, d, load, observables,
                      depths=[d // 4, d // 2, 3 * d // 4, d], realisations=block, block=block,
                      batch=min(64, block))
    return parse_scene(text, source=f"bench:{case}")


def variants(sizes, specs):
    """Engine time per realisation of scene variants (case, load, observables), with their
    channels and the kernels' time alone. The variants are timed in turn, repetition by
    repetition, so that a slow drift of the machine hits them all alike."""
    from ..plan import Plan

    plans = [Plan(_engine_scene(sizes, *spec)) for spec in specs]
    timers = []
    for plan in plans:
        plan.warmup()
        timers.append((_block_timer(plan), _kernel_timer(plan, plan.scene.ensemble.batch)))
        timers[-1][0](), timers[-1][1]()
    block, kern = [[] for _ in plans], [[] for _ in plans]
    for _ in range(sizes.repeats):
        for i, (tb, tk) in enumerate(timers):
            block[i].append(tb())
            kern[i].append(tk())
    out = []
    for plan, tb, tk in zip(plans, block, kern):
        start, stop = plan.scene.ensemble.block_range(0)
        per_real = min(tb) / (stop - start)
        out.append({"s_per_realisation": per_real, "kernel_s_per_realisation": min(tk) / plan.scene.ensemble.batch,
                    "channels": list(plan.channel_names), "site_updates_per_s": plan.site_updates(1) / per_real})
    return out


def bench_only_what_is_asked(sizes, out):
    """Disorder off costs nothing, unasked observables cost nothing, loads share one pass."""
    out.section("3. Simulate only what the scene calls for (engine: plan.Plan, one core)",
                f"width {sizes.engine_width}, depth {sizes.engine_depth}, 4 recorded depths, "
                f"{sizes.engine_block} realisations per timed block, batch {min(64, sizes.engine_block)}")
    res = {"disorder": bench_disorder(sizes, out), "observables": bench_observables(sizes, out),
           "shared_pass": bench_shared_pass(sizes, out)}
    return res


def bench_disorder(sizes, out):
    groups = (("wave_noise", "wave_frozen", "wave_eps0", "wave_clean"),
              ("threeleg", "threeleg_zero", "threeleg_fixed"), ("qmodel", "qmodel_zero", "qmodel_fixed"))
    res, rows = {}, []
    for group in groups:
        times = dict(zip(group, variants(sizes, [(c, "point = 1.0", "response = true") for c in group])))
        off = times[group[-1]]["s_per_realisation"]
        for c in group:
            t = times[c]["s_per_realisation"]
            res[c] = dict(times[c], relative_to_disorder_off=t / off)
            rows.append([CASES[c][0], f"{1e3 * t:.3f} ms", _e(times[c]["site_updates_per_s"]), f"{t / off:.2f}"])
    out.line("disorder: response to a point load; amplitude 0 or a zero-width p/q takes the "
             "disorder-free kernel path (last row of each group = 1):")
    out.table(["scene", "time / realisation", "site updates / s", "relative"], rows)
    return res


OBSERVABLE_VARIANTS = (  # name, load, observables
    ("response; point load only", "point = 1.0", "response = true"),
    ("response; point + gravity + overload", None, "response = true"),
    ("response + negative", None, "response = true\nnegative = true"),
    ("response + histogram", None, "response = true\nhistogram = { bins = 160, range = [-2.0, 6.0] }"),
    ("response + correlation", None, "response = true\ncorrelation = true"),
    ("all four", None, ("response = true\nnegative = true\nhistogram = { bins = 160, range = [-2.0, 6.0] }"
                        "\ncorrelation = true")),
)
FULL_LOAD = 'point = 1.0\ngravity = 1.0\noverload = { dist = "uniform", lo = 0.0, hi = 2.0 }'


def bench_observables(sizes, out):
    res, rows = {}, []
    measured = variants(sizes, [("threeleg", load or FULL_LOAD, obs) for _, load, obs in OBSERVABLE_VARIANTS])
    for (name, _, _), v in zip(OBSERVABLE_VARIANTS, measured):
        t, k = v["s_per_realisation"], v["kernel_s_per_realisation"]
        res[name] = dict(v, observables_share=max(t - k, 0.0) / t)
        rows.append([name, "+".join(v["channels"]), f"{1e3 * t:.3f} ms", f"{1e3 * k:.3f} ms",
                     f"{100 * max(t - k, 0.0) / t:.0f}%"])
    out.line("observables (three-leg, p ~ U[0, 1]): channels follow from the observables, not from the "
             "loads; 'kernel' is the kernels alone for those channels:")
    out.table(["observables", "channels", "time / realisation", "kernel", "observables' share"], rows)
    return res


def bench_shared_pass(sizes, out):
    res, rows = {}, []
    for case in ("wave_noise", "threeleg", "qmodel"):
        load = 'point = 1.0\noverload = { dist = "uniform", lo = 0.0, hi = 2.0 }'
        a, b, ab = variants(sizes, [(case, load, "response = true"), (case, load, "correlation = true"),
                                    (case, load, "response = true\ncorrelation = true")])
        two, one = a["s_per_realisation"] + b["s_per_realisation"], ab["s_per_realisation"]
        res[case] = {"point_s": a["s_per_realisation"], "fluct_s": b["s_per_realisation"],
                     "one_pass_s": one, "two_scenes_s": two, "saved_fraction": 1.0 - one / two}
        parts = f"{1e3 * a['s_per_realisation']:.3f} + {1e3 * b['s_per_realisation']:.3f} = {1e3 * two:.3f} ms"
        rows.append([CASES[case][0], parts, f"{1e3 * one:.3f} ms", f"{100 * (1 - one / two):.0f}%"])
    out.line("two loads (point: response, overload: correlation) in one pass against two scenes of one "
             "each; the medium is drawn once per layer for both channels:")
    out.table(["model", "two scenes", "one pass", "saved"], rows)
    return res
