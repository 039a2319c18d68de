"""Figures from arrays (jamcli.figures.arrays): each draws a non-blank PNG from synthetic
data; bad input raises."""

import numpy as np
import pytest

pytest.importorskip("matplotlib")

from jamcli.figures import arrays as af  # noqa: E402

RNG = np.random.default_rng(0)


def check_png(fig, path):
    from matplotlib.image import imread

    af.save(fig, path)
    assert path.stat().st_size > 2000
    img = imread(path)
    assert img.ndim == 3 and img.shape[0] > 200 and img.shape[1] > 200
    flat = img.reshape(-1, img.shape[-1])
    assert np.unique(flat[::37], axis=0).shape[0] > 20  # not one colour: something drawn


def spectra(D=12, F=300):
    om = np.linspace(0, 3, F)
    lines = np.array([0.5, 0.9, 1.3, 1.8, 2.4])
    delta = np.logspace(-8, -3, D)
    P = np.array(
        [
            d**2
            * (
                1e-9
                + np.exp(-(((om - 1.3) / 0.02) ** 2))
                + (d > 1e-6) * sum(np.exp(-(((om - w) / 0.02) ** 2)) / w**2 for w in lines)
            )
            for d in delta
        ]
    )
    return delta, om, P, lines


def test_packing(tmp_path):
    n, L = 12, 3.9
    pos = RNG.uniform(0, L, (n, 2))
    pos[0] = [0.1, 0.1]  # crosses two boundaries: images at three other corners
    d = np.where(np.arange(n) < 8, 1.0, 1.4)
    rat = np.zeros(n, bool)
    rat[3] = True
    check_png(
        af.packing_figure(pos, d, L, rat, RNG.normal(size=(n, 2)), title="t"), tmp_path / "pack.png"
    )
    check_png(af.packing_figure(pos, d, L), tmp_path / "pack0.png")


def test_spectrum_map(tmp_path):
    delta, om, P, lines = spectra()
    for norm in ("max", "delta2", None):
        check_png(
            af.spectrum_map_figure(delta, om, P, lines, omega_k=1.3, delta_c=1e-6, normalize=norm),
            tmp_path / f"map{norm}.png",
        )


def test_harmonicity(tmp_path):
    delta = np.logspace(-8, -3, 20)
    dcs = np.array([1e-7, 1e-6, 1e-5])
    A = np.array([np.where(delta < d, 1.0, np.exp(-(delta - d) / d)) for d in dcs])
    dN = 1.0 - A
    check_png(af.harmonicity_figure(delta, A, dN, [3, 7, 11], delta_ca=dcs), tmp_path / "harm.png")
    check_png(
        af.harmonicity_figure(delta, A, dN, [3, 7, 11], delta_ca=1e-6), tmp_path / "harm1.png"
    )


def test_deltac_comparison(tmp_path):
    dc = 10 ** RNG.uniform(-8, -3, 40)
    da = dc * (1 + RNG.normal(0, 1e-4, 40))
    da[0] = np.nan  # skipped
    check_png(af.deltac_comparison_figure(dc, da), tmp_path / "cmp.png")


def test_harmonicity_offset(tmp_path):
    off = np.logspace(-9, -3, 15)
    A = np.array(
        [np.clip(1 - RNG.uniform(0.5, 2, (6, 1)) * off * n * 1e5, 0, 1) for n in (1, 100, 10000)]
    )
    check_png(af.harmonicity_offset_figure(off, A, [1, 100, 10000]), tmp_path / "off.png")
    # per-mode offsets, some at or below δ_c: symmetric-log axis
    off2 = np.tile(np.linspace(-1e-6, 1e-4, 15), (6, 1))
    check_png(af.harmonicity_offset_figure(off2, A, [1, 100, 10000]), tmp_path / "off2.png")


def test_deltac_statistics(tmp_path):
    groups, means = [], []
    for N in (60, 240):
        for dp in (1e-2, 1e-5):
            x = (RNG.pareto(1.0, 500) + 1) * 0.3
            groups.append(dict(N=N, dphi=dp, delta_c=x * dp / N))
            means.append(
                dict(
                    N=N,
                    dphi=dp,
                    delta_c_mean=dp / N**0.7,
                    delta_c_err=dp / N,
                    E_star=dp**2 / N**1.7,
                )
            )
    check_png(af.deltac_distribution_figure(groups), tmp_path / "dist.png")
    check_png(af.deltac_scaling_figure(means), tmp_path / "scal.png")
    for m in means:
        del m["E_star"]
    check_png(af.deltac_scaling_figure(means), tmp_path / "scal1.png")


@pytest.mark.parametrize(
    "call, match",
    [
        (lambda: af.packing_figure(np.zeros((4, 3)), np.ones(4), 2.0), "positions"),
        (lambda: af.packing_figure(np.zeros((4, 2)), np.ones(5), 2.0), "diameters"),
        (
            lambda: af.packing_figure(np.zeros((4, 2)), np.ones(4), 2.0, mode=np.zeros((3, 2))),
            "mode",
        ),
        (lambda: af.packing_figure(np.zeros((4, 2)), np.ones(4), -1.0), "L"),
        (
            lambda: af.spectrum_map_figure(
                np.logspace(-8, -3, 5), np.arange(10.0), np.ones((10, 5)), [1.0]
            ),
            "power",
        ),
        (
            lambda: af.spectrum_map_figure(
                np.array([0.0, 1.0]), np.arange(3.0), np.ones((2, 3)), [1.0]
            ),
            "positive",
        ),
        (
            lambda: af.harmonicity_figure(
                np.logspace(-8, -3, 5), np.ones((2, 5)), np.ones((2, 4)), [1, 2]
            ),
            "dNc",
        ),
        (
            lambda: af.harmonicity_figure(
                np.logspace(-8, -3, 5), np.ones((3, 5)), np.ones((3, 5)), [1, 2]
            ),
            "A",
        ),
        (lambda: af.deltac_comparison_figure(np.ones(3), np.ones(4)), "delta_ca"),
        (lambda: af.harmonicity_offset_figure(np.ones(4), np.ones((2, 3, 5)), [1, 2]), "offsets"),
        (lambda: af.harmonicity_offset_figure(np.ones(5), np.ones((2, 3, 5)), [1]), "n_values"),
        (lambda: af.deltac_distribution_figure([dict(N=12, delta_c=[1.0])]), "dphi"),
        (lambda: af.deltac_scaling_figure([]), "empty"),
    ],
)
def test_bad_shapes_raise(call, match):
    with pytest.raises(ValueError, match=match):
        call()


def test_missing_matplotlib_message(monkeypatch):
    import builtins

    real = builtins.__import__

    def fake(name, *a, **k):
        if name.startswith("matplotlib"):
            raise ImportError("no matplotlib")
        return real(name, *a, **k)

    monkeypatch.setattr(builtins, "__import__", fake)
    with pytest.raises(ImportError, match=r"pip install 'jamcli\[plot\]'"):
        af.deltac_comparison_figure(np.ones(3), np.ones(3))


def _overlaps(fig):
    """Pairs of visible, non-empty tick labels of one axis less than 6 px apart on the canvas
    (touching labels read as one: "3×10⁻³4×10⁻³")."""
    fig.canvas.draw()
    r = fig.canvas.get_renderer()
    bad = []
    for ax in fig.axes:
        for axis in (ax.xaxis, ax.yaxis):
            labels = [
                t
                for t in axis.get_majorticklabels() + axis.get_minorticklabels()
                if t.get_visible()
                and t.get_text()
                and axis.get_view_interval().min()
                <= t.get_position()[axis is ax.yaxis]
                <= axis.get_view_interval().max()
            ]
            boxes = [(t.get_text(), t.get_window_extent(r)) for t in labels]
            bad += [
                (a, b)
                for i, (a, ba) in enumerate(boxes)
                for b, bb in boxes[i + 1 :]
                if ba.padded(3).overlaps(bb.padded(3))
            ]
    return bad


def test_deltac_comparison_labels_do_not_overlap():
    """δ_c within one decade (issue 21: 2×10⁻³ 3×10⁻³ 4×10⁻³ … overlapped on the x axis);
    the right panel's title is the caller's note, and nothing else computes a statistic."""
    dc = np.array([1.3e-3, 1.5e-3, 7.1e-3])
    fig = af.deltac_comparison_figure(
        dc, dc * (1 + np.array([3e-4, 6e-4, 4e-2])), note="ensemble: median 6.0e-06"
    )
    assert _overlaps(fig) == []
    assert fig.axes[1].get_title() == "ensemble: median 6.0e-06"
    for ax in fig.axes:  # at least two labelled decades on each axis
        for axis in (ax.xaxis, ax.yaxis):
            lo, hi = sorted(axis.get_view_interval())
            assert np.log10(hi / lo) >= 1 - 1e-12


def test_save_writes_the_format_of_the_suffix(tmp_path):
    fig = af.deltac_comparison_figure(np.ones(3), np.ones(3))
    for suffix, magic in ((".pdf", b"%PDF"), (".png", b"\x89PNG"), (".PDF", b"%PDF")):
        af.save(fig, tmp_path / f"f{suffix}")
        assert (tmp_path / f"f{suffix}").read_bytes()[:4] == magic
    with pytest.raises(ValueError, match=r"suffix \.foo names no figure format; use one of"):
        af.save(fig, tmp_path / "f.foo")
    assert not (tmp_path / "f.foo").exists()
