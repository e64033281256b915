"""The chi-square distribution's quantile and tail in pure Python (no scipy at import).

The estimators need ``chi2.ppf(confidence, dof)`` for their gates and windows, a handful of
values per configuration; importing ``scipy.stats`` for them costs the service half a second
and tens of MB. The regularized incomplete gamma function is summed as its series below
``a + 1`` and as its continued fraction above (Numerical Recipes, 3rd ed., section 6.2), and the
quantile is found by Newton's method on ``log F`` against ``log x``, which converges from any
start for this monotone, log-concave-enough function. Tested equal to
``scipy.stats.chi2.ppf`` and ``.sf`` to 1e-12 relative over the degrees of freedom and
probabilities the project uses (tests/filter/test_chi_square.py).
"""

from __future__ import annotations

import math

_EPS = 1e-17
_TINY = 1e-300
_MAX_TERMS = 10_000


def _log_prefactor(a: float, y: float) -> float:
    """log(y^a e^-y / Gamma(a))."""
    return a * math.log(y) - y - math.lgamma(a)


def _lower_series(a: float, y: float) -> float:
    """P(a, y) / (y^a e^-y / Gamma(a)) by the series (for y < a + 1)."""
    ap, term = a, 1.0 / a
    total = term
    for _ in range(_MAX_TERMS):
        ap += 1.0
        term *= y / ap
        total += term
        if abs(term) < abs(total) * _EPS:
            break
    return total


def _upper_fraction(a: float, y: float) -> float:
    """Q(a, y) / (y^a e^-y / Gamma(a)) by the continued fraction, modified Lentz (y >= a + 1)."""
    b = y + 1.0 - a
    c = 1.0 / _TINY
    d = 1.0 / b
    h = d
    for i in range(1, _MAX_TERMS):
        an = -i * (i - a)
        b += 2.0
        d = an * d + b
        d = _TINY if abs(d) < _TINY else d
        c = b + an / c
        c = _TINY if abs(c) < _TINY else c
        d = 1.0 / d
        delta = d * c
        h *= delta
        if abs(delta - 1.0) < _EPS:
            break
    return h


def _log_tails(a: float, y: float) -> tuple[float, float]:
    """(log P(a, y), log Q(a, y)), each accurate where it is the small one."""
    pre = _log_prefactor(a, y)
    if y < a + 1.0:
        log_lower = pre + math.log(_lower_series(a, y))
        return log_lower, math.log1p(-math.exp(log_lower))
    log_upper = pre + math.log(_upper_fraction(a, y))
    return math.log1p(-math.exp(log_upper)), log_upper


def sf(x: float, dof: float) -> float:
    """P(X > x) for X chi-square with ``dof`` degrees of freedom (``scipy.stats.chi2.sf``)."""
    if dof <= 0:
        raise ValueError(f"dof must be > 0, got {dof}")
    if x <= 0.0:
        return 1.0
    if math.isinf(x):
        return 0.0
    return math.exp(_log_tails(0.5 * dof, 0.5 * x)[1])


def cdf(x: float, dof: float) -> float:
    """P(X <= x) (``scipy.stats.chi2.cdf``)."""
    if dof <= 0:
        raise ValueError(f"dof must be > 0, got {dof}")
    if x <= 0.0:
        return 0.0
    if math.isinf(x):
        return 1.0
    return math.exp(_log_tails(0.5 * dof, 0.5 * x)[0])


def ppf(probability: float, dof: float) -> float:
    """The x with P(X <= x) = ``probability`` (``scipy.stats.chi2.ppf``), for 0 < p < 1.

    Near 1 the tail ``1 - p`` is matched instead (as scipy does, from the same float ``p``).
    """
    if dof <= 0:
        raise ValueError(f"dof must be > 0, got {dof}")
    if not 0.0 < probability < 1.0:
        if probability == 0.0:
            return 0.0
        if probability == 1.0:
            return math.inf
        raise ValueError(f"probability must be in [0, 1], got {probability}")
    a = 0.5 * dof
    upper = probability > 0.5
    log_target = math.log1p(-probability) if upper else math.log(probability)
    t = math.log(_start(a, probability))  # t = log y, y = x / 2
    for _ in range(200):
        y = math.exp(t)
        log_p, log_q = _log_tails(a, y)
        value = log_q if upper else log_p
        # d log F / d log y = +-y f(y) / F(y), f the gamma density
        slope = math.exp(_log_prefactor(a, y) - value)
        step = (value - log_target) / (-slope if upper else slope)
        t -= step
        if abs(step) < 1e-15:
            break
    return 2.0 * math.exp(t)


def _start(a: float, probability: float) -> float:
    """A first y (x / 2): Wilson and Hilferty's cube, or the lower tail's power law."""
    z = _normal_quantile(probability)
    k = 2.0 * a
    cube = 1.0 - 2.0 / (9.0 * k) + z * math.sqrt(2.0 / (9.0 * k))
    if cube > 0.0 and probability > 0.05:
        return 0.5 * k * cube**3
    # P(a, y) ~ y^a / Gamma(a + 1) for small y
    return max(math.exp((math.log(probability) + math.lgamma(a + 1.0)) / a), 1e-300)


def _normal_quantile(p: float) -> float:
    """A rough standard normal quantile (a start only): Tukey's lambda approximation."""
    return 4.91 * (math.pow(p, 0.14) - math.pow(1.0 - p, 0.14))
