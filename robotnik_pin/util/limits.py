"""The documented size limit of a run: checked before anything is solved or allocated.

A run is a number of configurations (one per time of its grid). Its cost is estimated before the
solve, so that a run that cannot fit is refused in a second, with the numbers, instead of failing
after minutes (or with numpy's ``MemoryError`` while allocating the grid).

- Every run, streamed to files or kept in memory, is limited to ``max_configurations``
  (:data:`DEFAULT_MAX_CONFIGURATIONS` unless the caller raises it; the CLI's
  ``--max-configurations``).
- A run kept whole in memory (a :class:`~robotnik_pin.core.trajectory.Trajectory` from Python) is also
  refused when its estimated memory exceeds ``max_memory`` (:data:`DEFAULT_MAX_MEMORY`). Runs
  written to files are streamed in chunks, so their memory does not grow with their length.

The estimates are per configuration: :data:`BYTES_PER_CONFIGURATION_MEMORY` (q, v, a, the 17-point
table and the solver report, plus the transient work arrays of the loop) and
:data:`BYTES_PER_CONFIGURATION_CSV` (one CSV row of 307 numbers at full precision).
"""

from __future__ import annotations

import math

from robotnik_pin.exceptions import InputError

__all__ = [
    "BYTES_PER_CONFIGURATION_CSV",
    "BYTES_PER_CONFIGURATION_MEMORY",
    "DEFAULT_MAX_CONFIGURATIONS",
    "DEFAULT_MAX_MEMORY",
    "check_run_size",
    "format_bytes",
]

#: Largest number of configurations of one run unless raised (5·10⁶: 14 h of a wheel log at 100 Hz).
DEFAULT_MAX_CONFIGURATIONS = 5_000_000
#: Largest estimated memory of a run kept whole in memory (bytes).
DEFAULT_MAX_MEMORY = 8 * 1024**3
#: Memory of one configuration of an in-memory trajectory (bytes): 43 + 306 float64 of q, v, a and
#: the table, the solver report, and the per-configuration work arrays of the loop.
BYTES_PER_CONFIGURATION_MEMORY = 4096
#: One CSV row: 307 numbers written with 17 significant digits (about 24 characters each).
BYTES_PER_CONFIGURATION_CSV = 307 * 24


def format_bytes(n: float) -> str:
    """``n`` bytes as a short human-readable string (``"7.4 GB"``)."""
    for unit in ("B", "kB", "MB", "GB", "TB", "PB"):
        if abs(n) < 1000 or unit == "PB":
            return f"{n:.0f} {unit}" if unit == "B" else f"{n:.3g} {unit}"
        n /= 1000
    return f"{n:.3g} PB"  # pragma: no cover


def check_run_size(
    configurations: float,
    *,
    in_memory: bool = False,
    max_configurations: int | None = None,
    max_memory: float | None = None,
    name: str = "configurations",
) -> int:
    """Refuse a run that exceeds the size limit; return its number of configurations.

    Args:
        configurations: Number of configurations of the run (may be a float such as
            ``duration / dt + 1``, possibly huge or non-finite).
        in_memory: The whole run is kept in memory (also check ``max_memory``).
        max_configurations: The limit (default :data:`DEFAULT_MAX_CONFIGURATIONS`).
        max_memory: Memory limit of an in-memory run, bytes (default :data:`DEFAULT_MAX_MEMORY`).
        name: What to name in the error (an option or key, e.g. ``"--duration/--dt"``).

    Raises:
        InputError: the run is above a limit; the message gives the numbers and how to raise it.
    """
    limit = DEFAULT_MAX_CONFIGURATIONS if max_configurations is None else int(max_configurations)
    mem_limit = DEFAULT_MAX_MEMORY if max_memory is None else float(max_memory)
    if not math.isfinite(configurations) or configurations < 1:
        raise InputError(f"gives {configurations} configurations; a run needs a finite, positive "
                         "number", name=name)
    n = int(configurations)
    csv = n * BYTES_PER_CONFIGURATION_CSV
    memory = n * BYTES_PER_CONFIGURATION_MEMORY
    if n > limit:
        raise InputError(
            f"{n:.3e} configurations exceed the limit of {limit:.3e} (CSV about "
            f"{format_bytes(csv)}, in memory about {format_bytes(memory)}); raise it with "
            "--max-configurations (max_configurations= from Python)", name=name)
    if in_memory and memory > mem_limit:
        raise InputError(
            f"{n:.3e} configurations kept in memory need about {format_bytes(memory)}, above the "
            f"limit of {format_bytes(mem_limit)}; write the run to files (streamed, bounded memory) "
            "or raise max_memory=", name=name)
    return n
