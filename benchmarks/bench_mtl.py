"""MTL robustness: this library vs rtamt 0.4.10 offline, in the same run.

    python benchmarks/bench_mtl.py [--samples 100000] [--repeats 3]

Prints seconds per evaluation (best of ``--repeats``), the ratio rtamt / ours, and the
online monitor's cost per sample. Ratios, not absolute times, are what to compare: the
machines are shared.
"""

from __future__ import annotations

import argparse
import time

import numpy as np

from intermittent_env.mtl import Box, Monitor, parse, robustness_signal
from intermittent_env.scenarios import paper_scenario

NESTED = "G F[0,10] G[0,5] x > 0"


def _box_rtamt(box: Box) -> str:
    names = ("px", "py", "pz")
    parts = [f"({n} >= {lo!r}) and ({n} <= {hi!r})" for n, lo, hi in zip(names, box.lo, box.hi,
                                                                         strict=True)]
    return "(" + " and ".join(parts) + ")"


def rtamt_spec(spec_name: str, regions: dict[str, Box]) -> str:
    g1, g2, d, e = (_box_rtamt(regions[k]) for k in ("G1", "G2", "D", "E"))
    if spec_name == "phi_p2":
        return (f"(always(eventually[0:6]({g1} or {g2}))) and (always({d})) and "
                f"(not(eventually(always[0:2]({e}))))")
    return "always(eventually[0:10](always[0:5](x > 0.0)))"


def best_of(fn, repeats: int) -> float:
    times = []
    for _ in range(repeats):
        t = time.perf_counter()
        fn()
        times.append(time.perf_counter() - t)
    return min(times)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--samples", type=int, default=100_000)
    ap.add_argument("--repeats", type=int, default=3)
    args = ap.parse_args()
    import rtamt

    n = args.samples
    rng = np.random.default_rng(0)
    scenario = paper_scenario(2)
    regions = dict(scenario.regions)
    y0 = np.cumsum(rng.normal(scale=3.0, size=(n, 3)), axis=0) % 60 - 30
    y0[:, 2] = np.abs(y0[:, 2]) % 12 + 1
    x = np.sin(np.arange(n) / 7.0) + 0.3 * rng.normal(size=n)
    cases = {
        "phi_p2": (scenario.phi_p, {"y0": y0},
                   {"px": y0[:, 0], "py": y0[:, 1], "pz": y0[:, 2]}),
        "nested": (parse(NESTED), {"x": x}, {"x": x}),
    }
    print(f"robustness over {n} samples (best of {args.repeats}), seconds")
    print(f"{'formula':<8} {'ours':>10} {'rtamt':>10} {'rtamt/ours':>11}  robustness at t=0")
    for name, (phi, trace, flat) in cases.items():
        ours_s = best_of(lambda phi=phi, trace=trace: robustness_signal(
            phi, trace, "weak", regions), args.repeats)
        spec = rtamt.StlDiscreteTimeOfflineSpecification()
        for var in flat:
            spec.declare_var(var, "float")
        spec.spec = rtamt_spec(name, regions)
        spec.parse()
        data = {"time": list(range(n))} | {k: v.tolist() for k, v in flat.items()}
        theirs: list = []
        rt_s = best_of(lambda spec=spec, data=data, out=theirs: out.append(spec.evaluate(data)),
                       args.repeats)
        ours = robustness_signal(phi, trace, "weak", regions)
        print(f"{name:<8} {ours_s:>10.4f} {rt_s:>10.4f} {rt_s / ours_s:>10.1f}x  "
              f"ours {ours[0]:.4f}, rtamt {theirs[-1][0][1]:.4f}")
    for name, (phi, trace, _) in cases.items():
        m = Monitor(phi, regions)
        key = next(iter(trace))
        k = min(n, 20_000)
        t = time.perf_counter()
        for j in range(k):
            m.update({key: trace[key][j]})
        per = (time.perf_counter() - t) / k
        print(f"online monitor {name}: {per * 1e6:.1f} us per sample over {k} samples, "
              f"residual size {m.size}")


if __name__ == "__main__":
    main()
