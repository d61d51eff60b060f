"""Numbers for reading: 3 significant digits, thousands separators, and always a unit.

One place decides how a time, a rate, a percentage or a count is printed, so every table and
chart label agrees. Times come in milliseconds (the results file's unit) and are scaled to the
unit that reads best (ns, us, ms, s). Relative times are printed as the paper prints them:
signed, two decimals (+0.00%, -65.11%).
"""

from __future__ import annotations

import math

SIG = 3
DASH = "\u2013"  # en dash, for ranges and empty cells
MISSING = DASH

_TIME_UNITS = (("s", 1e3), ("ms", 1.0), ("\u00b5s", 1e-3), ("ns", 1e-6))
_SI = ((1e15, "P"), (1e12, "T"), (1e9, "G"), (1e6, "M"), (1e3, "k"))


def round_sig(x: float, sig: int = SIG) -> float:
    if x == 0 or not math.isfinite(x):
        return x
    return float(f"{x:.{sig - 1}e}")


def sig(x: float, sig: int = SIG, thousands: bool = True) -> str:
    """`x` to `sig` significant digits in plain notation: 0.00312, 4.18, 273, 12,300."""
    if x is None:
        return MISSING
    if not math.isfinite(x):
        return "nan" if math.isnan(x) else ("inf" if x > 0 else "-inf")
    if x == 0:
        return "0"
    r = round_sig(x, sig)
    exponent = math.floor(math.log10(abs(r)))
    decimals = max(0, sig - 1 - exponent)
    text = f"{r:,.{decimals}f}" if thousands else f"{r:.{decimals}f}"
    return text


def time_unit(ms: float) -> tuple[str, float]:
    """The unit a time of `ms` milliseconds reads best in, and its size in milliseconds."""
    a = abs(round_sig(ms))
    if a == 0:
        return "ms", 1.0
    for name, size in _TIME_UNITS:
        if a >= size:
            return name, size
    return _TIME_UNITS[-1]


def time(ms: float | None, unit: tuple[str, float] | None = None) -> str:
    """A time given in milliseconds: '4.18 s', '850 ms', '12.3 \u00b5s'."""
    if ms is None:
        return MISSING
    name, size = unit or time_unit(ms)
    return f"{sig(ms / size)} {name}"


def time_range(lo_ms: float, hi_ms: float) -> str:
    """A min-max range in the unit of its upper end: '4.10 \u2013 4.30 s'."""
    unit = time_unit(hi_ms)
    return f"{sig(lo_ms / unit[1])} {DASH} {time(hi_ms, unit)}"


def relative(fraction: float | None) -> str:
    """A relative change as the paper prints it: +0.00%, -65.11%."""
    if fraction is None or not math.isfinite(fraction):
        return MISSING
    pct = round(fraction * 100, 2)
    if pct == 0:
        pct = 0.0  # no "-0.00%"
    return f"{pct:+.2f}%"


def percent(value: float | None) -> str:
    """A value already in percent: 18.2%, 3.07%, 100%."""
    if value is None:
        return MISSING
    return f"{sig(value)}%"


def si(value: float | None, unit: str) -> str:
    """SI prefixes for rates and sizes: '13.6 GB/s', '438 MB/s', '1.20 G rays/s'."""
    if value is None:
        return MISSING
    sep = "" if unit[:1] in ("B", "F", "b") or unit.startswith("/") else " "
    for size, prefix in _SI:
        if abs(round_sig(value)) >= size:
            return f"{sig(value / size)} {prefix}{sep}{unit}"
    return f"{sig(value)} {unit}".rstrip()


def count(value: float | None, unit: str = "") -> str:
    """A count: exact with separators below a million (1,001), SI above (1.23 M)."""
    if value is None:
        return MISSING
    suffix = f" {unit}" if unit else ""
    if float(value).is_integer() and abs(value) < 1e6:
        return f"{int(value):,}{suffix}"
    if abs(value) >= 1e6:
        for size, prefix in _SI:
            if abs(round_sig(value)) >= size:
                return f"{sig(value / size)} {prefix}{suffix}"
    return f"{sig(value)}{suffix}"


def param(value) -> str:
    """A sweep parameter as a label: 1,000 spheres are printed exactly."""
    if isinstance(value, bool):
        return str(value).lower()
    if isinstance(value, int):
        return f"{value:,}"
    if isinstance(value, float):
        return f"{value:,}" if value.is_integer() else sig(value)
    return str(value)


_PLURAL = {"sector": "sectors", "warp": "warps", "cycle": "cycles"}
_PERCENT_UNITS = {"%", "pct", "percent"}
_BYTE_UNITS = {"B", "byte", "bytes"}


def metric(value: float | None, unit: str) -> str:
    """A metric value in the unit the profiler reported."""
    if value is None:
        return MISSING
    u = (unit or "").strip()
    if u in _PERCENT_UNITS:
        return percent(value)
    if u in _BYTE_UNITS:
        return si(value, "B")
    if u in ("B/s", "byte/s", "bytes/s", "byte/second"):
        return si(value, "B/s")
    if u.endswith("/s") or u.endswith("/second"):
        return si(value, u.replace("/second", "/s"))
    if u == "ms":
        return time(value)
    if u in ("ns", "nsecond"):
        return time(value * 1e-6)
    if u in ("us", "usecond", "\u00b5s"):
        return time(value * 1e-3)
    if u in ("s", "second"):
        return time(value * 1e3)
    if u in ("", "count", "inst", "instructions", "sector", "sectors", "warp", "cycle", "cycles"):
        return count(value, _PLURAL.get(u, "" if u == "count" else u))
    return f"{sig(value)} {u}"


def ms_label(unit: str = "ms") -> str:
    return f"Time ({unit})"


def speedup(ratio: float | None) -> str:
    """A speed-up (baseline time / this time): '12.3\u00d7', '1.00\u00d7', '0.512\u00d7'."""
    if ratio is None or not math.isfinite(ratio):
        return MISSING
    return f"{sig(ratio)}\u00d7"
