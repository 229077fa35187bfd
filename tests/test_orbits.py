"""Periodic orbits through the real gearbox FMU (fmpy): shooting, multipliers, continuation.

Validation against independent references: the linearised system's exp(A T), a long
brute-force run, the variational equations of the library, the brute-force sweep.
"""

from __future__ import annotations

import numpy as np
import pytest
import scipy.linalg

from cosim.continuation import Continuation, ContinuationSettings
from cosim.orbit_branch import load, save
from cosim.orbit_driver import follow
from cosim.orbit_fmu import PeriodMapFMU
from cosim.shooting import ShootingError, ShootingMap, floquet, shoot, transient_guess
from gearbox_fmu.model import initial_state, linear_matrices
from gearbox_fmu.parameters import Parameters
from gearbox_fmu.variational import jacobian, monodromy


@pytest.fixture(scope="module")
def fmu(fmu_path):
    f = PeriodMapFMU(fmu_path)
    yield f
    f.close()


@pytest.fixture(scope="module")
def fig7_ds(fmu_path):
    """The quick Fig. 7 up/down sweep (50-900 rad/s), as a (branch, value) Dataset (slow tests)."""
    from cosim.orbits import fig7_sweep, sweep_dataset

    return sweep_dataset(fig7_sweep(True, progress=False, fmu=fmu_path))


@pytest.fixture
def pm(fmu):
    """A fresh period map (no step count or scales left by another test) over the module's instance."""
    return ShootingMap(fmu)


def _match(a: np.ndarray, b: np.ndarray) -> float:
    """Largest distance between two multiplier sets matched greedily (nearest first)."""
    a, b = list(a), list(b)
    worst = 0.0
    for x in sorted(a, key=lambda m: -abs(m)):
        j = int(np.argmin([abs(x - y) for y in b]))
        worst = max(worst, abs(x - b.pop(j)))
    return worst


def test_linear_limit_multipliers_equal_exp_AT(pm):
    """Contact kept (δ > b throughout), ρ = 0: the multipliers are eig(exp(A T)) of the linearised
    system (spec "Linearised modes"), the free rotation's pair apart, to 1e-6."""
    p = Parameters(omega1=300.0, rho1=0.0, rho2=0.0, er=2e-6, Tdr=0.0, Tgr=0.0)
    fine = ShootingMap(PeriodMapFMU(pm.fmu.path, h_max=2.5e-6))  # RK4 error of exp(A T) below 1e-7
    try:
        o = shoot(fine, p, initial_state(p), 1, tol=1e-9)
    finally:
        fine.close()
        fine.fmu.close()
    assert o.delta_min > p.b  # the linear limit holds on the orbit
    M, C, K = linear_matrices(p, in_contact=True)
    Mi = np.linalg.inv(M)
    A = np.block([[np.zeros((8, 8)), np.eye(8)], [-Mi @ K, -Mi @ C]])
    mu = np.linalg.eigvals(scipy.linalg.expm(A * p.T))
    mu_el = mu[np.argsort(np.abs(mu - 1.0))[2:]]  # drop the free rotation's double 1
    assert _match(o.floquet.elastic, mu_el) < 1e-6
    # the free rotation: a Jordan pair at 1, so its computed pair splits by ~ the square root of the
    # monodromy's error
    assert np.allclose(o.floquet.mu[o.floquet.rigid], 1.0, atol=1e-3)


def test_shot_orbit_equals_brute_force_steady_state(pm):
    """ρ = 0 (no drift of the free rotation: brute force converges), ω1 = 150 rad/s with impacts on
    both flanks: the shot orbit equals a 500-period run's end state to 1e-8 (scaled, relative)."""
    p = Parameters(omega1=150.0, rho1=0.0, rho2=0.0)
    o = shoot(pm, p, transient_guess(pm, p, 0.5), 1, tol=1e-12)
    assert o.delta_max > p.b and o.delta_min < -p.b  # impacts on both flanks
    assert o.floquet.stable
    brute = pm.run(p, initial_state(p), 500)["y"]
    S = pm.split(p)
    dz = S.z(o.y0) - S.z(brute)
    assert np.linalg.norm(dz) / np.linalg.norm(S.z(brute)) < 1e-8
    assert abs(o.psidot_residual) < 1e-9


def test_fd_and_variational_monodromy_agree_with_crossings(pm):
    """Table 1 at ω1 = 300 rad/s (impacts: δ crosses ±b 40 times a period): the FMU's
    finite-difference monodromy equals the library's variational one to 1e-5; the saltation
    matrices are the identity (f is continuous at ±b)."""
    p = Parameters(omega1=300.0)
    o = shoot(pm, p, transient_guess(pm, p, 1.0), 1, tol=1e-10)
    v = monodromy(p, o.y0, 1)
    assert v.crossings >= 20
    assert v.saltation_deviation < 1e-5
    S = pm.split(p)
    Mv = S.L @ v.Phi @ S.B
    Mfd = o.floquet.M
    assert np.linalg.norm(Mfd - Mv) / np.linalg.norm(Mv) < 1e-5
    assert _match(floquet(Mfd).elastic, floquet(Mv).elastic) < 1e-5
    # the two paths locate the crossings to different tolerances: the same trajectory to ~1e-8
    assert np.allclose(v.y, pm.run(p, o.y0, 1)["y"], rtol=1e-6, atol=1e-12)


def test_variational_jacobian_is_the_derivative_of_the_equations():
    """A = ∂F/∂y against central differences of the model's right-hand side (both sides of ±b)."""
    from gearbox_fmu.model import derivative

    p = Parameters(omega1=300.0)
    for shift in (0.0, -7e-5):  # in contact; inside the backlash
        y = initial_state(p)
        y[[1, 3, 9, 11]] += [1e-6, 0.1 + shift / p.rb1, 0.01, 0.3]
        A = jacobian(p, 0.0123, y)
        S = np.r_[
            [1e-4, 1e-5, 1e-5, 1e-4, 1e-5, 1e-5, 1e-4, 1e-4], [1e-2, 1e-3, 1e-3, 1e-2, 1e-3, 1e-3, 1e-2, 1e-2]
        ]
        Afd = np.column_stack(
            [
                (derivative(p, 0.0123, y + e) - derivative(p, 0.0123, y - e)) / (2 * e[j])
                for j, e in enumerate(np.diag(S * 1e-3))
            ]
        )
        assert np.max(np.abs(A - Afd) / (np.abs(Afd).max(axis=0) + 1e-30)) < 1e-5


def test_continuation_saves_loads_plots(pm, tmp_path):
    """A short 1T branch: converged points, multipliers, netCDF round trip, figure and report."""
    from cosim.orbits import plot, report_section

    st = ContinuationSettings(lam_scale=1.0, h0=1.0, h_max=3.0, samples_per_T=64)
    brs = follow(pm, Parameters(), "omega1", 150.0, 156.0, settings=st, t_transient=0.5)
    b = brs[0]
    assert len(b) >= 3 and abs(b.lam[-1] - 156.0) < 1e-9 and b.lam[0] == 150.0
    assert b.stable.all()
    assert all(x1max >= x1min for x1max, x1min in zip(b.x1_max, b.x1_min, strict=True))
    path = save(brs, tmp_path / "o.nc")
    back = load(path)[0]
    assert np.array_equal(back.lam, b.lam) and np.allclose(np.array(back.mu), np.array(b.mu))
    assert [e.kind for e in back.events] == [e.kind for e in b.events]
    assert back.messages == b.messages
    fig = plot(brs)
    assert fig.axes[1].get_xlabel() == "omega1 [rad/s]"
    html = report_section(brs)
    assert html.startswith("<section id='orbits'>") and "data:image/png;base64," in html


def test_bad_input_keeps_branch_and_names_point(pm):
    """A parameter leaving its bound mid-branch ends it with a message naming the value; the
    points before stay; a start that does not converge names the point."""
    p = Parameters(omega1=300.0, rho1=0.3e-6)
    o = shoot(pm, p, transient_guess(pm, p, 0.5), 1, tol=1e-9)
    cont = Continuation(
        pm,
        Parameters(omega1=300.0),
        "rho1",
        -2e-6,
        1e-6,
        settings=ContinuationSettings(lam_scale=1e-7, h0=1.0, samples_per_T=0),
    )
    b = cont.run(cont.start(o, -1.0))
    assert len(b) >= 2 and min(b.lam) >= 0.0
    assert "rho1=" in b.messages[-1] and "must be >= 0" in b.messages[-1]
    with pytest.raises(ShootingError, match=r"omega1=300 rad/s: Newton did not converge"):
        shoot(pm, p, initial_state(p) * 0.0, 1, max_iter=1)
    brs = follow(pm, Parameters(), "b", -1e-6, -0.5e-6)  # refused everywhere: every start fails
    assert len(brs) == 1 and len(brs[0]) == 0
    assert "b=-1e-06 m" in brs[0].messages[0] and "must be >= 0" in brs[0].messages[0]


@pytest.mark.slow
def test_fig7_stability_agrees_with_brute_force(fmu_path, fig7_ds):
    """Fig. 7 range: at >= 95 % of the quick sweep's 1T points (up and down) a stable 1T orbit
    exists at the same ω1."""
    from cosim.orbits import agreement, compute

    ds = fig7_ds
    brs = compute("omega1", 50.0, 900.0, sweep=ds, fmu=fmu_path, progress=False, switch_pd=False)
    ag = agreement(brs, ds)
    assert ag["total"] >= 40 and ag["fraction"] >= 0.95, ag


def test_fold_near_200_located_and_passed(pm):
    """From the resonant 1T orbit at 190 rad/s (a transient lands on it) the branch rises to the
    fold near 200 rad/s, is located there (a real multiplier at +1, dλ/ds through zero) and comes
    back unstable, with no second fold, until single shooting's limit (max_radius)."""
    st = ContinuationSettings(lam_scale=8.5, samples_per_T=0)
    brs = follow(pm, Parameters(), "omega1", 190.0, 205.0, t_transient=1.0, gap=20.0, settings=st)
    b = brs[0]
    folds = [e for e in b.events if e.kind == "LP"]
    assert len(folds) == 1 and 199.9 < folds[0].lam < 200.2, b.summary()
    assert min(abs(m - 1.0) for m in folds[0].mu) < 0.02
    k = folds[0].index
    lam = np.asarray(b.lam)
    assert b.stable[:k].all() and not b.stable[k + 2 :].any()
    assert np.all(np.diff(lam[: k + 1]) > 0) and np.all(np.diff(lam[k + 1 :]) < 0)
    assert lam[-1] < 195.0 and "max_radius" in b.messages[-1]


@pytest.mark.slow
def test_jump_near_200_is_the_upper_fold_and_a_non_periodic_attractor(fmu_path, fig7_ds):
    """Where the up and down sweeps disagree near 200 rad/s: the up sweep's resonant 1T branch
    ends at a located fold between its last 1T value and the next grid value; beyond the fold the
    branch comes back unstable (the saddle between the two attractors) over the whole disagreement
    with no second fold: the down sweep's attractor there is not a 1T orbit (n != 1), so the lower
    end of the jump is that attractor's end, not a fold of the 1T branch."""
    from cosim.orbits import agreement, compute

    ds = fig7_ds.sel(value=slice(180.0, 240.0))
    v = ds["value"].values
    differ = [x for x in agreement([], ds)["up_down_differ"] if 180.0 < x < 210.0]
    assert differ, "the sweeps agree near 200 rad/s"
    up_1T = [x for i, x in enumerate(v) if int(ds["n"].values[0, i]) == 1]
    top = max(x for x in up_1T if x <= max(differ))  # the up sweep's last 1T value of the jump
    nxt = min(x for x in v if x > top)
    assert int(ds["n"].values[0, list(v).index(nxt)]) != 1
    for x in differ:  # the down sweep is on another, non-1T attractor there
        assert int(ds["n"].values[1, list(v).index(x)]) != 1
    brs = compute("omega1", 180.0, 210.0, sweep=ds, fmu=fmu_path, progress=False, switch_pd=False)
    folds = [e.lam for b in brs for e in b.events if e.kind == "LP"]
    assert len(folds) == 1 and top < folds[0] < nxt, folds
    b = next(b for b in brs if any(e.kind == "LP" for e in b.events))
    k = next(e.index for e in b.events if e.kind == "LP")
    lam, stable = np.asarray(b.lam), b.stable
    assert np.all(np.diff(lam[: k + 1]) > 0) and np.all(np.diff(lam[k + 1 :]) < 0)  # one turn
    assert lam[-1] < min(differ) and not stable[k + 2 :].any()  # unstable back past the jump
    for x in differ:  # at each value: the stable resonant orbit (up sweep's) and the saddle
        dm = float(ds["delta_max"].values[0, list(v).index(x)])
        assert any(abs(c - dm) < 0.05 * Parameters().b for c in b.stable_at(x))
        i = int(np.argmin(np.where(np.arange(len(lam)) > k, np.abs(lam - x), np.inf)))
        assert not stable[i]


@pytest.mark.slow
def test_branch_switching_at_a_period_doubling(fmu_path, fig7_ds):
    """Seeded by the sweep's 1T point at 720 rad/s, the 1T branch loses stability at a period
    doubling near 733 rad/s (a multiplier at -1); the branch switched onto there starts near the
    PD point (its BP mark) with orbits that repeat after 2T but not after T."""
    from cosim.orbits import compute

    st = ContinuationSettings(lam_scale=8.5)  # the arclength of the whole Fig. 7 range
    brs = compute(
        "omega1", 720.0, 740.0, sweep=fig7_ds, fmu=fmu_path, progress=False, switch_pd=True, settings=st
    )
    pd = [e for e in brs[0].events if e.kind == "PD"]
    assert pd and abs(pd[0].lam - 733.4) < 0.5 and min(abs(m + 1.0) for m in pd[0].mu) < 0.02
    two = [b for b in brs if b.n == 2 and len(b)]
    assert two, [b.summary() for b in brs]
    b = two[0]
    bp = [e for e in b.events if e.kind == "BP"]
    assert bp and abs(bp[0].lam - pd[0].lam) < 2.0
    with PeriodMapFMU(fmu_path) as fm:
        pm = ShootingMap(fm)
        p = Parameters(omega1=b.lam[0])
        S = pm.split(p)
        z0 = S.z(b.y0[0])
        g1 = np.linalg.norm((S.z(fm.run(p, b.y0[0], 1)["y"]) - z0)[:14])
        g2 = np.linalg.norm((S.z(fm.run(p, b.y0[0], 2)["y"]) - z0)[:14])
    assert g2 < 1e-4 * max(1.0, np.linalg.norm(z0)) and g1 > 100 * g2, (g1, g2)


def test_cli_orbits(fmu_path, tmp_path, capsys):
    """`gearbox-cosim orbits` writes the branches and the figure; a bad range is refused by name."""
    from cosim.cli import main
    from cosim.orbit_branch import load

    out = tmp_path / "o.nc"
    rc = main(
        [
            "orbits",
            "--range",
            "150",
            "153",
            "--lam-scale",
            "1",
            "--sweep",
            "none",
            "--out",
            str(out),
            "--fmu",
            str(fmu_path),
            "--no-progress",
        ]
    )
    assert rc == 0 and out.with_suffix(".png").stat().st_size > 10_000
    b = load(out)[0]
    assert b.lam[0] == 150.0 and abs(b.lam[-1] - 153.0) < 1e-9
    assert "1T branch in omega1" in capsys.readouterr().out
    assert main(["orbits", "--range", "900", "50", "--out", str(out), "--fmu", str(fmu_path)]) == 2
    assert "LO must be below HI" in capsys.readouterr().err


def test_monodromy_in_parallel_instances_equals_serial(fmu, pm):
    """The perturbed runs split over two worker processes (own FMU instances) give the same
    monodromy, bit for bit, as one instance."""
    p = Parameters(omega1=600.0)
    y = transient_guess(pm, p, 0.1)
    z = pm.split(p).z(y)
    par = ShootingMap(fmu, workers=2)
    try:
        assert np.array_equal(par.monodromy(p, z, 1), pm.monodromy(p, z, 1))
    finally:
        par.close()
