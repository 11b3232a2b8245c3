"""Review findings in session 13's binary frames of the lockstep ring
(bridge/_oneway.c's rf_* codec and its set-up, bridge/ringframe.py the
reference, bridge/oneway.py): each test fails on the code before its fix.
A compiled path that cannot take what the schema declares keeps the
Python path (JSON frames), as every other compiled path does."""

from __future__ import annotations

import os
import subprocess
import sys
import textwrap

import pytest

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))


def _child(code: str, **env) -> subprocess.CompletedProcess:
    """Run code in a fresh interpreter (the schema is changed there before the
    layouts are derived from it)."""
    return subprocess.run([sys.executable, "-c", textwrap.dedent(code)], capture_output=True, text=True,
                          timeout=300, cwd=ROOT, env=dict(os.environ, PYTHONPATH=ROOT, PHOENIX_ROOT=ROOT, **env))


# A schema that bridge/ringframe.py derives a layout from but bridge/_oneway.c
# has no room for (RF_MAX_ENUM 32 values, RF_MAX_FIELDS 64 fields): before the
# fix init() raised ValueError ("layouts are not bridge.ringframe.LAYOUTS"), so
# that `import bridge.service` failed and no service could start at all.
_BEYOND = {
    "enum": 'SCHEMA.types["head_command"]["fields"]["mode"]["values"] = [f"m{i}" for i in range(40)]',
    "fields": 'SCHEMA.types["sonar"]["fields"].update({f"x{i}": {"type": "float"} for i in range(70)})',
}


def _beyond_the_c_limits(change: str) -> subprocess.CompletedProcess:
    return _child(f"""
        from bridge.schema import SCHEMA
        {change}
        import bridge.service
        from bridge import oneway, ringframe
        print(repr(oneway.FRAMES), repr(oneway.COMPILED_REASON), oneway.FRAMES_REASON)
        # the Python reference still takes the frames of that layout
        m = {{"type": "head_command", "mode": ringframe.LAYOUTS["head_command"][2][0][2][-1], "center": 0.0, "width": 1.0, "step": 0.5, "end": False}}
        assert ringframe.decode(ringframe.encode(m, 3)) == {{**m, "seq": 3}}
        """)


@pytest.mark.process
def test_a_ring_enum_beyond_the_c_limit_keeps_json_frames_and_the_service_starts():
    r = _beyond_the_c_limits(_BEYOND["enum"])
    assert r.returncode == 0, r.stderr[-2000:]
    frames, compiled, reason = r.stdout.split(" ", 2)
    assert frames == "''", r.stdout                     # no binary frames offered: JSON, today's bytes
    assert compiled.startswith("'bridge/_oneway.c"), r.stdout   # the compiled receive and send are kept
    assert "limits" in reason, r.stdout


@pytest.mark.process
def test_a_ring_type_with_more_fields_than_the_c_takes_keeps_json_frames():
    r = _beyond_the_c_limits(_BEYOND["fields"])
    assert r.returncode == 0, r.stderr[-2000:]
    assert r.stdout.startswith("'' 'bridge/_oneway.c") and "limits" in r.stdout, r.stdout
