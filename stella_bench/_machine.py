"""The machine a process runs on, as the results record it beside their timings.

Two things in a result depend on the CPU and not on the code: every timing, and the last bits of
the learned detectors' outputs (onnxruntime and torch pick their convolution kernels for the
instruction set). This project's sessions ran on hosts that differ in both: on 2026-12-20 a
Zen 5 EPYC with AVX-512, on 2026-12-22 a Zen 3 EPYC (family 25, model 1) with AVX2 only, where
`recurrent`'s detection took 1.65 x as long and its leaderboard rows moved by up to 8e-5
(relative) while every other row stayed equal bit for bit. A virtual machine's model name alone
("AMD EPYC") does not tell them apart, so the record keeps the family and model numbers and the
widest vector instructions the CPU reports.
"""

from __future__ import annotations

import functools
import os
import platform
from pathlib import Path
from typing import Any

__all__ = ["describe", "machine", "parse_cpuinfo"]

#: The vector instruction sets that decide which kernels the numerical libraries run, widest
#: first, as /proc/cpuinfo names them, with the label the record gives them.
_VECTOR_FLAGS = (
    ("avx512f", "avx512"),
    ("avx2", "avx2"),
    ("avx", "avx"),
    ("sse4_2", "sse4.2"),
    ("asimd", "neon"),
)


def parse_cpuinfo(text: str) -> dict[str, Any]:
    """The CPU of a Linux ``/proc/cpuinfo`` text: ``cpu`` (model name, with family and model
    where the text gives them) and ``vector_isa`` (the widest of ``_VECTOR_FLAGS`` its flags
    list, '' when none). Only the first processor's block is read: they are all alike here."""
    fields: dict[str, str] = {}
    for line in text.splitlines():
        if not line.strip():
            if fields:
                break  # the first processor's block ends at its blank line
            continue
        key, _, value = line.partition(":")
        fields.setdefault(key.strip().lower(), value.strip())
    name = fields.get("model name") or fields.get("cpu model") or fields.get("hardware", "")
    family, model = fields.get("cpu family"), fields.get("model")
    if family and model and model.isdigit():
        name = f"{name} (family {family}, model {model})".strip()
    flags = set((fields.get("flags") or fields.get("features") or "").split())
    isa = next((label for flag, label in _VECTOR_FLAGS if flag in flags), "")
    return {"cpu": name, "vector_isa": isa}


@functools.cache
def machine() -> dict[str, Any]:
    """This process's machine: ``cpu``, ``vector_isa`` (`parse_cpuinfo`; on a system without
    /proc/cpuinfo, `platform.processor` and ''), ``cores`` (logical CPUs) and ``system``."""
    try:
        cpu = parse_cpuinfo(Path("/proc/cpuinfo").read_text(encoding="utf-8", errors="replace"))
    except OSError:
        cpu = {"cpu": platform.processor() or platform.machine(), "vector_isa": ""}
    return {**cpu, "cores": os.cpu_count() or 1, "system": f"{platform.system()} {platform.machine()}"}


def describe(record: dict[str, Any] | None) -> str:
    """One line for a machine record: 'AMD EPYC (family 25, model 1), avx2, 2 cores'."""
    if not record:
        return "not recorded"
    parts = [record.get("cpu") or "unknown CPU"]
    if record.get("vector_isa"):
        parts.append(str(record["vector_isa"]))
    if record.get("cores"):
        parts.append(f"{record['cores']} cores")
    return ", ".join(parts)
