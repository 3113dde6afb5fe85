"""The first run says it compiles (issue 21): ``mmctl._jit.on_compile`` fires when numba
compiles, never when it loads a function from its on-disk cache; ``mmctl --version``."""
from __future__ import annotations

import subprocess
import sys
import textwrap
from importlib import metadata

from mmctl.sim.jit_step import COMPILE_ESTIMATE_S

_PROBE = textwrap.dedent("""
    import sys
    sys.path.insert(0, sys.argv[1])
    from mmctl._jit import njit, on_compile
    import kern
    fired = []
    with on_compile(lambda: fired.append(1)):
        kern.f(2.0)
        kern.f(3.0)            # same types: no second compile
    print(len(fired))
""")


def _probe(tmp_path, cache_dir):
    env = {"NUMBA_CACHE_DIR": str(cache_dir), "PATH": "/usr/bin:/bin"}
    p = subprocess.run([sys.executable, "-c", _PROBE, str(tmp_path)], capture_output=True,
                       text=True, env=env, cwd=str(tmp_path.parent), timeout=300)
    assert p.returncode == 0, p.stderr
    return int(p.stdout.strip().splitlines()[-1])


def test_on_compile_fires_on_a_cold_cache_only(tmp_path):
    import mmctl
    mod = tmp_path / "src"
    mod.mkdir()
    (mod / "kern.py").write_text(textwrap.dedent("""
        from mmctl._jit import njit

        @njit
        def f(x):
            return x * x + 1.0
    """))
    # the probe imports this worktree's mmctl, whatever the current folder
    (mod / "mmctl").symlink_to(next(iter(mmctl.__path__)))
    cache = tmp_path / "cache"
    assert _probe(mod, cache) == 1          # cold: numba compiles, once for both calls
    assert any(cache.rglob("*.nbi"))        # ...and wrote its cache
    assert _probe(mod, cache) == 0          # warm: loaded from the cache, nothing said
    (mod / "kern.py").write_text((mod / "kern.py").read_text().replace("1.0", "2.0"))
    assert _probe(mod, cache) == 1          # the source changed: compiles again


def test_a_warm_run_does_not_say_compiling(tmp_path):
    args = [sys.executable, "-m", "mmctl", "run", "paper", "--duration", "0.01",
            "--no-figures"]
    first = subprocess.run(args + ["--out", str(tmp_path / "a")], capture_output=True,
                           text=True, timeout=600)
    assert first.returncode == 0, first.stderr
    said = [line for line in first.stderr.splitlines() if "compiling kernels" in line]
    assert said in ([], [f"mmctl: compiling kernels (once, about {COMPILE_ESTIMATE_S} s; "
                         f"later runs load them from the cache)"])
    second = subprocess.run(args + ["--out", str(tmp_path / "b")], capture_output=True,
                            text=True, timeout=600)
    assert second.returncode == 0 and "compiling" not in second.stderr, second.stderr


def test_version_is_the_package_metadata():
    p = subprocess.run([sys.executable, "-m", "mmctl", "--version"], capture_output=True,
                       text=True, timeout=120)
    assert p.returncode == 0 and p.stdout.strip() == f"mmctl {metadata.version('mmctl')}"
