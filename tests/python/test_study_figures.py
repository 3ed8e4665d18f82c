"""The study's rates and figures (scripts/study.py): a success rate's 95 % Wilson score interval
against the formula, its text in summary.md, and figures drawn at any case count."""

import math
import sys
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[2]
sys.path.insert(0, str(REPO / "scripts"))
import study  # noqa: E402

Z = 1.959963984540054


@pytest.mark.parametrize("k, n, lo, hi", [
    # 0/n and n/n: [0, z²/(n + z²)] and [n/(n + z²), 1], not the empty interval of p ± z√(pq/n).
    (0, 10, 0.0, Z * Z / (10 + Z * Z)),
    (10, 10, 10 / (10 + Z * Z), 1.0),
    # 5/10: centred on 1/2, half width z √(1/40 + z²/400) / (1 + z²/10).
    (5, 10, 0.5 - Z * math.sqrt(0.025 + Z * Z / 400) / (1 + Z * Z / 10),
     0.5 + Z * math.sqrt(0.025 + Z * Z / 400) / (1 + Z * Z / 10)),
])
def test_wilson_interval(k, n, lo, hi):
    got = study.wilson(k, n)
    assert got == pytest.approx((lo, hi), abs=1e-15), got


def test_wilson_known_values_and_limits():
    # The values to four digits, and SciPy's own Wilson interval (binomtest, without continuity
    # correction) on every k of 10.
    assert study.wilson(0, 10) == pytest.approx((0.0, 0.2775), abs=1e-4)
    assert study.wilson(10, 10) == pytest.approx((0.7225, 1.0), abs=1e-4)
    assert study.wilson(5, 10) == pytest.approx((0.2366, 0.7634), abs=1e-4)
    stats = pytest.importorskip("scipy.stats")
    for k in range(11):
        ci = stats.binomtest(k, 10).proportion_ci(confidence_level=0.95, method="wilson")
        assert study.wilson(k, 10) == pytest.approx((ci.low, ci.high), abs=1e-12), k
    # It narrows as n grows, always holds the point rate, and is undefined at n = 0.
    widths = [study.wilson(n // 2, n)[1] - study.wilson(n // 2, n)[0] for n in (2, 20, 200)]
    assert widths[0] > widths[1] > widths[2] > 0
    for n in range(1, 201):
        for k in range(n + 1):
            a, b = study.wilson(k, n)
            assert 0 <= a <= k / n <= b <= 1, (k, n, a, b)
    assert all(math.isnan(v) for v in study.wilson(0, 0))


def test_a_break_within_the_sampling_noise_is_marked():
    # Nominal 19 of 20 (76-99 %). 16 of 20 (58-92 %) is below 0.9 x 95 % but its interval
    # reaches the nominal one's: noise. 5 of 20 (11-47 %) is a break beyond it. 20 of 20 on every
    # level never breaks, and a method that never succeeds at the nominal level says so.
    def agg(*ks):
        return {("noise", v, "m"): {"n": 20, "k": k, "success": k / 20}
                for v, k in zip((0, 0.1, 0.2), ks)}
    info = {"levels": {"noise": [0, 0.1, 0.2]}}
    assert study.breaks(agg(19, 16, 5), info, "noise", "m") == "0.1 (n.s.)"
    assert study.breaks(agg(19, 18, 5), info, "noise", "m") == "0.2"
    assert study.breaks(agg(20, 20, 20), info, "noise", "m") == "> 0.2"
    assert study.breaks(agg(0, 5, 5), info, "noise", "m") == "never succeeds"


def test_rate_text_gives_the_interval_in_percent():
    assert study.rate_text({"n": 20, "k": 16, "success": 0.8}) == "80 % (58–92)"
    assert study.rate_text({"n": 2, "k": 2, "success": 1.0}) == "100 % (34–100)"


def fake_agg(cases, methods, levels, rate_of):
    agg = {}
    for name, vals in levels.items():
        for v in vals:
            for j, m in enumerate(methods):
                k = rate_of(j, v, cases)
                agg[(name, v, m)] = {"n": cases, "k": k, "success": k / cases,
                                     "t_conv": [1.0 + 0.1 * i for i in range(k)],
                                     "final_err": 1e-6, "excursion": 0.1, "max_rate": 1.0}
    return agg


@pytest.mark.parametrize("cases", [2, 20])
def test_figures_are_written_at_any_case_count(tmp_path, cases):
    """Every method at the same rate (the case that hid 4 of 7 lines): both PNGs are written,
    and the methods' markers sit at distinct x (the dodge), one marker style each."""
    import matplotlib
    matplotlib.use("Agg")
    from matplotlib import pyplot as plt

    methods = ["ekf2", "ekf1", "pinv", "transpose", "dls", "dls-adaptive", "nullspace-gradient"]
    levels = {"delay": [0.0, 1.0, 2.0]}
    info = {"levels": levels, "methods": methods, "cases": cases}
    agg = fake_agg(cases, methods, levels, lambda j, v, n: n if v == 0 else n // 2)
    drawn = []
    real_savefig = plt.Figure.savefig

    def spy(fig, path, **kw):
        ax = fig.axes[0]
        # One ErrorbarContainer per method: its label, and its data line (x, marker).
        drawn.append({c.get_label(): (tuple(c.lines[0].get_xdata()), c.lines[0].get_marker())
                      for c in ax.containers})
        drawn[-1]["title"] = fig._suptitle.get_text()
        return real_savefig(fig, path, **kw)

    plt.Figure.savefig = spy
    try:
        study.figures(agg, info, tmp_path)
    finally:
        plt.Figure.savefig = real_savefig
    assert (tmp_path / "success.png").stat().st_size > 0 and (tmp_path / "tconv.png").stat().st_size > 0
    for d in drawn:
        assert f"{cases} cases per point" in d.pop("title")
        assert sorted(d) == sorted(methods)
        xs = [x for x, _ in d.values()]
        assert len({x[0] for x in xs}) == len(methods), xs
        assert len({mk for _, mk in d.values()}) == len(methods)
