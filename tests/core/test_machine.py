"""The machine record beside the timings: read from /proc/cpuinfo texts written out here."""

from __future__ import annotations

from stella_bench._machine import describe, machine, parse_cpuinfo

ZEN3 = """processor	: 0
vendor_id	: AuthenticAMD
cpu family	: 25
model		: 1
model name	: AMD EPYC
flags		: fpu sse sse2 sse4_1 sse4_2 avx fma avx2 bmi2

processor	: 1
vendor_id	: AuthenticAMD
cpu family	: 25
model		: 1
model name	: AMD EPYC
flags		: fpu sse sse2 sse4_1 sse4_2 avx fma avx2 bmi2 avx512f
"""

ZEN5 = """processor	: 0
cpu family	: 26
model		: 2
model name	: AMD EPYC 9B45
flags		: fpu sse4_2 avx avx2 avx512f avx512bw avx512_vnni
"""

ARM = """processor	: 0
BogoMIPS	: 243.75
Features	: fp asimd evtstrm aes pmull sha1 sha2 crc32
CPU implementer	: 0x41
"""


def test_the_family_and_model_tell_two_epycs_apart_and_the_widest_vector_set_is_named():
    assert parse_cpuinfo(ZEN3) == {"cpu": "AMD EPYC (family 25, model 1)", "vector_isa": "avx2"}
    assert parse_cpuinfo(ZEN5) == {"cpu": "AMD EPYC 9B45 (family 26, model 2)", "vector_isa": "avx512"}


def test_only_the_first_processor_is_read():
    # The second block's avx512f (written in only to tell) is not the first processor's.
    assert parse_cpuinfo(ZEN3)["vector_isa"] == "avx2"


def test_an_arm_text_and_an_empty_one():
    assert parse_cpuinfo(ARM) == {"cpu": "", "vector_isa": "neon"}
    assert parse_cpuinfo("") == {"cpu": "", "vector_isa": ""}


def test_this_machine_and_the_one_line_description():
    here = machine()
    assert set(here) == {"cpu", "vector_isa", "cores", "system"} and here["cores"] >= 1
    record = {"cpu": "AMD EPYC (family 25, model 1)", "vector_isa": "avx2", "cores": 2}
    assert describe(record) == "AMD EPYC (family 25, model 1), avx2, 2 cores"
    assert describe(None) == "not recorded"
    assert describe({"cpu": "", "vector_isa": "", "cores": 0}) == "unknown CPU"
