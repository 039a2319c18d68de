"""Jamming protocol: bracket φ_J by compression/decompression, then go to φ_J + Δφ.

After Gao, Blawzdziewicz & O'Hern, PRE 74, 061304 (2006): random positions at φ_init, then
compression steps with energy minimisation after each; a step that jams (V/N above a floor
after minimisation) is undone and halved, so φ_J is bracketed. We accelerate the bisection with
an extrapolation that is exact on a fixed contact network near jamming: there V ∝ (φ − φ_J)^α
(α = 2 spring/rlj, 5/2 hertz) and the work relation dV/dφ = p A/φ (A = L² the box area) give

    φ − φ_J = α V φ / (p A)                                              (*)

from a single force-balanced state. A jammed state therefore predicts φ_J; the protocol jumps to
φ_J + Δφ_ref, re-minimises, and repeats until (*) agrees with Δφ_ref to ``dphi_rtol``. The
reference Δφ_ref = min(Δφ, ``dphi_ref``) is small, so the nonlinear corrections to (*), of
relative order Δφ_ref, are negligible. Targets above Δφ_ref are then reached by compressing the
reference packing in steps of at most a decade in Δφ (minimising after each), keeping its φ_J.
Every minimisation is FIRE followed by a Newton polish to machine-precision force balance.

Soft contact laws (Hertz, V ∝ u^{5/2}) get thresholds in the law's own scale: the unjammed
floor ∝ Δφ_ref^α, FIRE's coarse stop relative to the force f_V that goes with the energy per
particle (``force_scale_law``; sqrt(2V/N) is 100× too loose for Hertz at u = 1e-8), the Newton
target scaled by the ratio of Hertz to spring contact forces at the current Δφ, and FIRE's
step from the target's stiffness V″(Δφ_ref/2) ∝ √Δφ_ref. A packing that fails restarts from
a new random state ``attempt_rng(seed, k)`` (``max_attempts`` in all).
"""

import math

import numpy as np

from ..interactions.forces import max_force, pressure
from ..interactions.neighbors import build_pairs
from ..interactions.potentials import EXPONENT, HERTZ, RLJ, SPRING, STIFFNESS, pair_terms
from ..interactions.rattlers import find_rattlers
from .fire import (
    MAX_STEPS,
    ZERO_ENERGY,
    fire,
    lowest_mode,
    max_stiffness,
    newton_polish,
    state,
    ulp_polish,
)
from .settings import Protocol

LARGE_DIAMETER = 1.4
#: FIRE's largest step is DT_FACTOR / sqrt(k) for contact stiffness k [ε/σ²] (unit masses)
DT_FACTOR = 0.5
#: the soft start stops as unjammed below this energy per particle [ε]: far below any
#: jammed state's, so in practice it runs to ``fire_ftol``
SOFT_START_ETOL = 1e-20
#: leading coefficient c of V = c u^α at small overlap u (ε): spring ½, Hertz 2/5, rlj 36
#: (q = (1 − u)^−6 − 1 ≈ 6u, V = q²)
_LEADING = {SPRING: 0.5, HERTZ: 0.4, RLJ: 36.0}


def force_scale_law(pot):
    """(fcoef, fpow) with f_V² = fcoef (V/N)^fpow the contact force that goes with energy V/N
    per particle at small overlap: V = c u^α, |V′| = α c u^(α−1) give f² = α² c^(2/α)
    V^(2 − 2/α) (spring: 2V, Hertz: 6.25·0.4^0.8 V^1.2, rlj: 144 V). FIRE's coarse stop
    compares the largest force with f_V, so it means the same for every law."""
    a, c = EXPONENT[pot], _LEADING[pot]
    return a * a * c ** (2.0 / a), 2.0 - 2.0 / a  # spring: exactly (2.0, 1.0)


def bidisperse_diameters(n):
    """(N,) diameters: N − round(N/3) small (σ = 1) first, then round(N/3) large (1.4σ)."""
    nl = int(round(n / 3))
    return np.concatenate([np.ones(n - nl), np.full(nl, LARGE_DIAMETER)])


#: spawn key of the random stream the drawn diameters of a packing come from (far from the
#: attempts' keys 0 … max_attempts − 2, so drawing sizes never shifts a start)
SIZE_STREAM = 2**32


def packing_diameters(kind, n, seed, values=None, width=0.0):
    """(N,) diameters [σ] of the packing with ``seed`` for a size distribution ``kind``:
    ``bidisperse`` (``bidisperse_diameters``); ``list``: ``values`` (N,) as given, or k values
    each repeated N/k times in order; ``uniform``: d = 1 + width·U[0, 1); ``lognormal``:
    d = exp(width·Z), Z standard normal (median 1). Drawn diameters come from the stream
    SeedSequence(seed, spawn_key=(SIZE_STREAM,)): a pure function of the seed, the same for
    every attempt of the packing."""
    if kind == "bidisperse":
        return bidisperse_diameters(n)
    if kind == "list":
        v = np.asarray(values, dtype=np.float64)
        if n % v.size:
            raise ValueError(f"{v.size} diameters do not split {n} disks into equal shares")
        return v.copy() if v.size == n else np.repeat(v, n // v.size)
    rng = np.random.default_rng(np.random.SeedSequence(seed, spawn_key=(SIZE_STREAM,)))
    if kind == "uniform":
        return 1.0 + width * rng.random(n)
    if kind == "lognormal":
        return np.exp(width * rng.standard_normal(n))
    raise ValueError(f"unknown size distribution {kind!r}")


def box_side(diam, phi):
    """Side L [σ] of the square box holding disks ``diam`` at packing fraction φ."""
    return math.sqrt(np.pi * np.sum(diam**2) / 4.0 / phi)


class PackingFailed(Exception):
    """A packing that cannot be made; the message is the reason stored with it."""


def attempt_rng(seed, attempt):
    """Random generator of attempt k for ``seed``: attempt 0 is ``default_rng(seed)`` (the
    packing made before restarts existed), attempt k ≥ 1 the k-th child of SeedSequence(seed)
    (spawn key k − 1): independent streams, a pure function of (seed, attempt)."""
    if attempt == 0:
        return np.random.default_rng(seed)
    return np.random.default_rng(np.random.SeedSequence(seed, spawn_key=(attempt - 1,)))


class _Jammer:
    def __init__(self, n, pot, seed, proto, attempt=0, diam=None):
        self.n, self.pot, self.proto = n, pot, proto
        self.diam = bidisperse_diameters(n) if diam is None else np.array(diam, dtype=np.float64)
        self.area = np.pi * np.sum(self.diam**2) / 4.0
        rng = attempt_rng(seed, attempt)
        self.L = box_side(self.diam, proto.phi_init)
        self.pos = rng.uniform(0.0, self.L, size=(n, 2))
        self.dt_spring = DT_FACTOR / math.sqrt(STIFFNESS[pot])
        self.dt_max = self.dt_spring
        self.mobile = np.ones(n, dtype=np.bool_)
        self.fire_steps = 0
        self.newton_steps = 0
        self.minimisations = 0
        self.jam_energy = 0.0
        self.fire_ftol = proto.fire_ftol
        self.k_floor = STIFFNESS[pot] / 16.0
        self.k_max = STIFFNESS[pot]
        self.ftol_target = proto.ftol
        # soft start: remove the random overlaps with the spring potential first, so stiff
        # potentials (rlj diverges as r → 0) never see near-coincident disks
        status, steps, *_ = fire(
            self.pos,
            self.L,
            self.diam,
            SPRING,
            self.mobile,
            ftol=proto.fire_ftol,
            etol=SOFT_START_ETOL,
            max_steps=proto.max_fire_steps,
            dt_max=DT_FACTOR / math.sqrt(STIFFNESS[SPRING]),
            skin=proto.skin,
        )
        self.fire_steps += steps

    def set_target(self, dphi_ref):
        """Scale the thresholds to the reference state: V/N below jam_factor·Δφ_ref^α counts
        as unjammed; FIRE's force tolerance is at most 2e-3 of the contact force at overlap
        Δφ_ref/2 (Hertzian forces, ∝ overlap^{3/2}, are tiny near jamming)."""
        self.jam_energy = self.proto.jam_factor * dphi_ref ** EXPONENT[self.pot]
        f_ref = -pair_terms(self.pot, 1.0 - 0.5 * dphi_ref, 1.0)[1]
        self.fire_ftol = min(self.proto.fire_ftol, 2e-3 * f_ref)
        # FIRE's step is set by the stiffest contact but capped at 0.5/sqrt(k_floor): the
        # stiffness at the target's overlap, and at most 4× the contact-law step (Hertz
        # contacts at overlap 1e-8 are 10⁴ times softer than at 1)
        self.k_floor = min(
            pair_terms(self.pot, 1.0 - 0.5 * dphi_ref, 1.0)[2], STIFFNESS[self.pot] / 16.0
        )
        self.set_force_scale(dphi_ref)

    def set_force_scale(self, dphi):
        """Scale the Newton target to the contact forces at Δφ: ``ftol`` holds for the
        spring's force −V′ at overlap Δφ/2; a softer law (Hertz: −V′ ∝ u^{3/2}) gets the same
        force balance relative to its own contact forces."""
        u = 0.5 * dphi
        ratio = -pair_terms(self.pot, 1.0 - u, 1.0)[1] / -pair_terms(SPRING, 1.0 - u, 1.0)[1]
        self.ftol_target = self.proto.ftol * min(1.0, ratio)

    @property
    def phi(self):
        return self.area / self.L**2

    def set_phi(self, phi):
        newL = math.sqrt(self.area / phi)
        self.pos *= newL / self.L
        self.L = newL

    def relax(self, full=True):
        """Minimise; return (jammed, stable, V, p, max |F|).

        ``full=False`` stops FIRE once the largest force is below ``frel_coarse`` times the
        state's own force scale sqrt(2V/N): enough to classify and to extrapolate φ_J.
        ``full=True`` continues with Newton to ``ftol``, tightening FIRE once when Newton
        fails; ``stable`` says the result is a true minimum (Newton converged and the lowest
        backbone eigenvalue is positive). Near jamming FIRE can stop at force ~fire_ftol on a
        nearly flat, slightly unstable valley (a hypostatic backbone); such a state is
        reported unstable and the caller moves φ instead of grinding FIRE further.
        """
        proto = self.proto
        self.minimisations += 1
        ftol_fire = self.fire_ftol
        frel = 0.0 if full else proto.frel_coarse
        stable = False
        # FIRE's step from the stiffest contact: Hertzian contacts soften as √overlap
        pairs = build_pairs(self.pos, self.L, self.diam, 0.0)
        k = max_stiffness(self.pos, self.L, self.diam, pairs, self.pot)
        self.k_max = max(k, self.k_floor)
        self.dt_max = DT_FACTOR / math.sqrt(self.k_max) if k > 0 else self.dt_spring
        ftol = self.ftol
        # FIRE then Newton; FIRE 100× tighter then Newton; last, FIRE alone to the target
        # itself (next to φ_J large packings have nearly singular, floppy directions along
        # which the Newton step leaves the basin while FIRE still creeps down)
        tolerances = (ftol_fire, max(0.01 * ftol_fire, 10.0 * ftol), 0.5 * ftol)
        for attempt, tol in enumerate(tolerances):
            budget = proto.max_fire_steps if attempt < 2 else min(proto.max_fire_steps, 200_000)
            fcoef, fpow = force_scale_law(self.pot)
            status, steps, e, w, fm = fire(
                self.pos,
                self.L,
                self.diam,
                self.pot,
                self.mobile,
                ftol=tol,
                etol=self.jam_energy,
                max_steps=budget,
                dt_max=self.dt_max,
                skin=proto.skin,
                frel=frel,
                fcoef=fcoef,
                fpow=fpow,
            )
            self.fire_steps += steps
            if status == ZERO_ENERGY or e < self.jam_energy * self.n:
                return False, False, e, pressure(w, self.L), fm
            if status == MAX_STEPS:
                if attempt:  # a tightened round: report unstable, let the caller move φ
                    break
                raise PackingFailed(
                    f"FIRE did not converge in {proto.max_fire_steps} steps "
                    f"(max force {fm:.2e} at phi={self.phi:.10f})"
                )
            if not full:
                return True, False, e, pressure(w, self.L), fm
            if attempt == 2:
                _, _, f, pairs, touching = state(self.pos, self.L, self.diam, self.pot)
                rattler, nc = find_rattlers(self.n, pairs, touching)
                fm = max_force(f)
                if fm <= ftol and nc >= 2 * int((~rattler).sum()) - 1:
                    stable = lowest_mode(self.pos, self.L, self.diam, self.pot, rattler)[0] > 0
                break
            fm, it, rattler = newton_polish(
                self.pos, self.L, self.diam, self.pot, self.ftol_target, dt_max=self.dt_max
            )
            self.newton_steps += it
            if rattler.all():
                return False, False, e, pressure(w, self.L), fm
            if fm <= ftol:
                lam, _ = lowest_mode(self.pos, self.L, self.diam, self.pot, rattler)
                stable = lam > 0
                break
        e, w, f, _, _ = state(self.pos, self.L, self.diam, self.pot)
        return e >= self.jam_energy * self.n, stable, e, pressure(w, self.L), fm

    @property
    def ftol(self):
        """Newton target: ``ftol``, raised to the round-off floor 4 ε_mach L k of the forces
        (positions are only known to ε_mach L; k the contact stiffness)."""
        k = self.k_max if self.pot == HERTZ else STIFFNESS[self.pot]  # Hertz: V″(0⁺) = 0
        return max(self.ftol_target, 4.0 * np.finfo(float).eps * self.L * k)

    def dphi_estimate(self, e, pres):
        """Δφ from (*) for a force-balanced jammed state (energy e [ε], pressure pres [ε/σ²])."""
        return EXPONENT[self.pot] * e * self.phi / (pres * self.L**2)

    def find_reference(self, dphi_ref):
        """Settle on a jammed state whose (*)-estimate of Δφ equals dphi_ref; return φ_J.

        Coarse minimisations bracket and extrapolate; once a coarse estimate is within
        ``coarse_window`` of the target, the state is minimised fully and checked.
        """
        proto = self.proto
        self.set_force_scale(dphi_ref)
        step = proto.dphi_step
        lo, hi = None, None
        failures = 0
        for _ in range(proto.max_cycles):
            phi = self.phi
            jammed, stable, e, pres, fm = self.relax(full=False)
            if jammed:
                est = self.dphi_estimate(e, pres)
                if abs(est / dphi_ref - 1.0) <= proto.coarse_window:
                    jammed, stable, e, pres, fm = self.relax(full=True)
                    if jammed and not stable:
                        # energy left but no stable minimum (floppy or a saddle): compress,
                        # by more each time, so that the packing finds its missing contacts
                        failures += 1
                        if failures > proto.max_unstable:
                            raise PackingFailed(
                                f"no stable MS packing near dphi={dphi_ref:.1e}: {failures} "
                                f"force-balanced states were floppy or saddles"
                            )
                        self.set_phi(phi + dphi_ref * 2.0**failures)
                        continue
            if jammed:
                hi = phi if hi is None else min(hi, phi)
                est = self.dphi_estimate(e, pres)
                phi_j = phi - est
                if abs(est / dphi_ref - 1.0) <= proto.dphi_rtol and stable:
                    return phi_j
                # approach from above by at most a factor jump_factor in Δφ at a time:
                # jammed states relax much faster than unjammed ones next to φ_J
                nxt = phi_j + max(dphi_ref, est / proto.jump_factor)
                if lo is not None and nxt <= lo:
                    if phi - lo > dphi_ref:
                        nxt = 0.5 * (lo + phi)
                    else:
                        # the bracket has closed below the target's scale while the state
                        # still extrapolates below lo: lo belonged to an earlier contact
                        # network (the packing rearranged since); trust the current one
                        lo = None
            else:
                lo = phi if lo is None else max(lo, phi)
                if hi is None:
                    nxt = phi + step
                else:
                    nxt = 0.5 * (phi + hi) if hi - phi > 1e-15 else phi + dphi_ref
                    hi = None if nxt >= hi else hi
            self.set_phi(nxt)
        raise PackingFailed(f"phi_J not bracketed within {proto.max_cycles} compression cycles")

    def run(self, dphi):
        proto = self.proto
        dphi_ref = min(dphi, proto.dphi_ref)
        self.set_target(dphi_ref)
        phi_j = self.find_reference(dphi_ref)
        cur = dphi_ref
        stable = True
        restarts = 0
        while cur < dphi * (1 - 1e-12):
            cur = min(proto.compress_factor * cur, dphi)
            self.set_phi(phi_j + cur)
            self.set_force_scale(cur)
            jammed, stable, e, pres, fm = self.relax()
            # (*) holds to O(Δφ) on a fixed network; a larger miss means the packing rearranged
            moved = jammed and abs(self.dphi_estimate(e, pres) / cur - 1) > 0.1 + 3.0 * cur
            if not jammed or moved:
                # the packing rearranged under compression and its jamming point moved:
                # measure φ_J of the new packing and compress it again
                restarts += 1
                if restarts > proto.max_restarts:
                    raise PackingFailed(f"phi_J kept moving while compressing to dphi={cur:.3g}")
                phi_j = self.find_reference(dphi_ref)
                cur = dphi_ref
        # the stored positions live in [0, L): wrap, then choose their last bits
        pos = self.pos - np.floor(self.pos / self.L) * self.L
        pos[pos >= self.L] = 0.0
        ulp_polish(pos, self.L, self.diam, build_pairs(pos, self.L, self.diam, 0.0), self.pot, 20)
        self.pos = pos
        e, w, f, pairs, touching = state(pos, self.L, self.diam, self.pot)
        fm = float(np.sqrt((f**2).sum(1)).max())
        rattler, nc = find_rattlers(self.n, pairs, touching)
        nb = int((~rattler).sum())
        out = dict(
            positions=pos,
            diameters=self.diam,
            box=self.L,
            phi=self.phi,
            phi_J=phi_j,
            energy=e,
            pressure=pressure(w, self.L),
            max_force=fm,
            n_backbone=nb,
            n_contacts=nc,
            fire_steps=self.fire_steps,
            newton_steps=self.newton_steps,
            minimisations=self.minimisations,
        )
        if not stable:
            out["reason"] = "not a stable minimum: Hessian has a negative eigenvalue"
        elif fm > self.ftol * 10:
            out["reason"] = f"force balance {fm:.2e} above tolerance {self.ftol * 10:.1e}"
        elif nc < 2 * nb - 1:
            out["reason"] = f"hypostatic: {nc} contacts < 2N'-1 = {2 * nb - 1}"
        return out


def make_packing(n, dphi, pot, seed, proto=None, diameters=None):
    """One MS packing of N disks at φ = φ_J + Δφ (potential id ``pot``): bidisperse, or of
    the given ``diameters`` (N,) [σ] (``packing_diameters``).

    Returns a dict with positions (N, 2) in [0, L), diameters (N,), box L, phi, phi_J,
    energy V [ε], pressure p [ε/σ²], max_force [ε/σ], backbone size N′ and contacts N_c,
    work counters, ``attempts`` (random starts used) and ``attempt_failures`` (the reasons
    of the failed ones), and ``reason`` when the packing failed a check (then it must not be
    used). A failed attempt restarts from the random state ``attempt_rng(seed, k)``, at most
    ``max_attempts`` in all; the work counters add up over the attempts. Raises
    PackingFailed (with ``attempts`` and ``attempt_failures``) when the last attempt could
    not produce a packing at all.
    """
    proto = proto or Protocol()
    failures = []
    work = dict.fromkeys(("fire_steps", "newton_steps", "minimisations"), 0)
    for attempt in range(max(1, proto.max_attempts)):
        jam = _Jammer(n, pot, seed, proto, attempt, diameters)
        try:
            res = jam.run(dphi)
        except PackingFailed as exc:
            res = {"reason": str(exc)}
        for k in work:
            work[k] += getattr(jam, k)
        if not res.get("reason"):
            break
        failures.append(f"attempt {attempt}: {res['reason']}")
    res.update(work, attempts=attempt + 1, attempt_failures=failures)
    if "positions" not in res:
        exc = PackingFailed(
            res["reason"]
            if attempt == 0
            else f"{attempt + 1} attempts failed; last: {res['reason']}"
        )
        exc.attempts, exc.attempt_failures = attempt + 1, failures
        raise exc
    return res
